"""spong_mj: Spong's Acrobot swing-up study (IEEE Control Systems, 1995) on MuJoCo and MJX."""

__version__ = "0.1.0"

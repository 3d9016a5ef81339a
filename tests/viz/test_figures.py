import numpy as np
import pytest
from PIL import Image

from spong_mj.cli.figures import main
from spong_mj.model import analytic
from spong_mj.viz.paper_figures import orbit_levels, separatrix_level, zero_dynamics_integral


def test_zero_dynamics_integral_is_conserved_by_eq23(params):
    """H is a first integral of eq. (23): dH/dt = 0 along its flow."""
    c = params.lumped()
    rng = np.random.default_rng(3)
    eta = rng.uniform(-4, 4, (50, 2))
    flow = analytic.zero_dynamics(c, eta)
    h = 1e-6
    dH_dq = (zero_dynamics_integral(c, eta[:, 0] + h, eta[:, 1]) - zero_dynamics_integral(c, eta[:, 0] - h, eta[:, 1])) / (2 * h)
    dH_dv = (zero_dynamics_integral(c, eta[:, 0], eta[:, 1] + h) - zero_dynamics_integral(c, eta[:, 0], eta[:, 1] - h)) / (2 * h)
    np.testing.assert_allclose(dH_dq * flow[:, 0] + dH_dv * flow[:, 1], 0, atol=1e-5)
    assert separatrix_level(c) == pytest.approx(zero_dynamics_integral(c, 0.0, 0.0))


def test_orbit_classification_matches_motion(model):
    """kp = 16 (H > H_sep) keeps rotating link 2; kp = 30 (H < H_sep) oscillates about pi."""
    levels = orbit_levels(model, np.array([16.0, 30.0]), [8.0])
    assert levels[0, 0] > 0 > levels[0, 1]


@pytest.mark.slow
def test_all_paper_figures_are_written(tmp_path):
    assert main(["--out", str(tmp_path), "--only", "fig2,fig3,fig4,fig3_4_orbits,fig5,fig6_fig7,energy"]) == 0
    pngs = sorted(tmp_path.glob("*.png"))
    assert [p.name for p in pngs] == ["fig2_zero_dynamics.png", "fig3_4_orbit_vs_kp.png", "fig3_sigma1_kp16_kd8.png",
                                      "fig4_sigma1_kp20_kd8.png", "fig5_sigma1_swing_up.png", "fig6_sigma2_swing_up.png",
                                      "fig7_energy.png", "fig_energy_shaping_swing_up.png"]
    for png in pngs:
        img = np.asarray(Image.open(png).convert("L"), dtype=float)
        assert img.shape[0] > 300 and img.shape[1] > 500
        assert img.std() > 10, f"{png.name} looks blank"


def test_unknown_figure_is_refused(command):
    proc = command("figures", "--only", "fig9")
    assert proc.returncode == 2 and "unknown figure 'fig9'" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.slow
def test_comparison_figure(model, tmp_path):
    from spong_mj.viz.paper_figures import fig_compare

    png = fig_compare(model, tmp_path, maps_dir=tmp_path, n=3, duration=4.0)
    img = np.asarray(Image.open(png).convert("L"), dtype=float)
    assert img.std() > 10
    for law in ("pfl1", "pfl2", "energy"):
        assert (tmp_path / f"compare_{law}.npz").exists()


def test_paper_figures_from_python_writes_what_is_asked_and_refuses_in_one_line(tmp_path):
    import jax

    import spong_mj as sm

    x64 = jax.config.jax_enable_x64
    written = sm.paper_figures(out=tmp_path / "figs", only=["fig2"])
    assert [p.name for p in written] == ["fig2_zero_dynamics.png"] and written[0].stat().st_size > 10_000
    assert jax.config.jax_enable_x64 == x64  # the global flag unchanged
    with pytest.raises(sm.InputError, match=r"^only 'fig9': allowed fig2, fig3"):
        sm.paper_figures(out=tmp_path, only=["fig9"])
    with pytest.raises(sm.InputError, match="looks like an image file") as info:
        sm.paper_figures(out=tmp_path / "f.png")
    assert info.value.flagged().startswith(f"--out {tmp_path / 'f.png'} looks like an image file: --out is the folder")

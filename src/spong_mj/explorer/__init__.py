"""The map explorer in the browser: `views` (what a map shows, in NumPy), `cells` (clicked cells run on MuJoCo C,
their videos), `figures` and `page` (the Bokeh document), `server` (`explore`), `static` (`explore_static`)."""

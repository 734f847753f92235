"""Navigation on 2D maps: maps (`maps`), collision-free regions in
(x, y, phi) by IRIS-ZO on the model file's collision geometry, cached per map
(`regions`), and the regions-over-map figure (`plots`).  The planning through
the regions is pure math in `cmd_drake.planning.gcs`; the scenario reference
is `cmd_drake.config.map_plan`."""

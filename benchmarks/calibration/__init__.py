"""Physics calibration: how far a perfect policy gets in this simulator, object by object.

    graspfom-bench calibrate --object-set ycb --robot floating --poses 5 --out runs/calib

:mod:`benchmarks.calibration.singulated` drops every object of a set alone on the table in ``poses``
seeded stable poses and executes the oracle's best grasps on each, from the same settled state;
:mod:`benchmarks.calibration.table` turns those rows (and, optionally, an oracle sweep of piles) into the
per-object table — outcome counts, the executed labels' μ, their gravity torque and offset from the centre
of mass, how well the collision hulls fit the mesh — as markdown, JSON and a plot.
"""

"""Mission planning (issue 18): from a scene and a list of objects to a flyable, lit mission.

Its own layer between ``lightcrew.run`` and ``lightcrew.evaluation`` (tests/test_layers.py):
it reads scenes, the controllers' route graph and formation, the mission format's checks and
the lighting gate's line-of-sight test, and nothing above. Entry points:
:func:`lightcrew.plan.planner.plan_mission` and :func:`lightcrew.plan.writer.write_plan`;
for an expert's mission, :func:`lightcrew.plan.repair.repair_mission` and
:func:`lightcrew.plan.repair_text.write_repaired` (``--from``); the command is
``lightcrew plan`` (lightcrew/commands/plan.py).
"""

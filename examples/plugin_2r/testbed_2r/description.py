"""The 2R in the testbed's symbolic terms: the derivation gives p, J, M, c, g from this alone.

``testbed derive two_r`` prints them; ``testbed derive two_r --check`` compares them
with MuJoCo's (two_r.xml with the scenario's numbers) at 20 seeded states.
"""

from sim.symbolic.description import Body, Joint, Param, Point, RobotDescription

_MINUS_Y = (0.0, -1.0, 0.0)

TWO_R = RobotDescription(
    name="two_r",
    plane=("x", "z"),
    gravity="g0",
    params=(*(Param(s, s) for s in ("l1", "l2", "m1", "m2")),
            Param("g0", "g0", assumption="nonnegative")),
    bodies=(
        Body("link1", ("0", "0", "0"), Joint("q1", "revolute", _MINUS_Y),
             "m1", ("l1/2", "0", "0"), "m1*l1**2/12"),
        Body("link2", ("l1", "0", "0"), Joint("q2", "revolute", _MINUS_Y),
             "m2", ("l2/2", "0", "0"), "m2*l2**2/12"),
    ),
    points=(Point("P", "link2", ("l2", "0", "0")),),
)

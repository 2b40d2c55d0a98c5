"""A plug-in file (``plugins: [plugin_3r_again.py]``): the built-in 3R once more, as data only."""

from sim import robots
from sim.params import Planar3RParams
from sim.robots.planar_chain import Link, PlanarChain

CHAIN = PlanarChain(
    name="planar3r_again",
    links=(Link("R", "l.0", "m.0"), Link("R", "l.1", "m.1"), Link("R", "l.2", "m.2")),
    plane="xz",
    gravity="g0",
)
robots.register(robots.RobotDefinition(
    name="planar3r_again", params=Planar3RParams, spec=CHAIN.spec, joints=CHAIN.joints,
    actuators=CHAIN.actuators, plane=CHAIN.plane, source=__file__))

"""The MuJoCo sim devices go through the contract suites: SimHand in lockstep, in real-time mode (paced by
a virtual "wall" clock so the suite stays deterministic) and with its world in its own process (real time),
SimGlove on a virtual clock."""

import time

import numpy as np

from teleimpedance.hal_sim.glove import SimGlove
from teleimpedance.hal_sim.hand import SimHand
from teleimpedance.runtime.clock import VirtualClock

from .harness import Subject


def _target(hand: SimHand):
    """The position target the simulated firmware is ramping to (rad)."""
    return lambda: None if hand.firmware is None else np.array(hand.firmware.target, dtype=float)


def _lockstep_hand() -> Subject:
    hand = SimHand(SimHand.Settings(object="soft_bottle"))
    return Subject(hand, advance=hand.world.advance, received=_target(hand))


def _realtime_hand() -> Subject:
    wall = VirtualClock()
    hand = SimHand(SimHand.Settings(object="hard_bottle", realtime=True), clock=wall)
    return Subject(hand, advance=lambda s: wall.advance(int(s * 1e9)), received=_target(hand))


def _process_hand() -> Subject:
    """The world in its own process on the real clock: device time is real time."""
    hand = SimHand(SimHand.Settings(object="hard_bottle", realtime=True, physics="process"))

    def received():
        target = hand.physics_target
        return None if target is None else np.array(target, dtype=float)

    def advance(seconds: float) -> None:
        time.sleep(seconds)
        if hand.state in ("inactive", "active"):
            hand.read()  # the newest state (and the physics target with it)

    return Subject(hand, advance=advance, received=received, cleanup=hand.finalize)


def _glove(motors: str):
    def factory() -> Subject:
        clock = VirtualClock()
        glove = SimGlove(SimGlove.Settings(motors=motors, seed=1), clock=clock)
        return Subject(glove, advance=lambda s: clock.advance(int(s * 1e9)))

    return factory


HAND = [("sim", _lockstep_hand), ("sim-realtime", _realtime_hand), ("sim-process", _process_hand)]
GLOVE = [("sim", _glove("all")), ("sim-nova2", _glove("nova2"))]


def _sim_skeleton() -> Subject:
    from teleimpedance.hal_sim.skeleton import SimSkeleton

    clock = VirtualClock()
    sk = SimSkeleton(SimSkeleton.Settings(script="teleop"), clock=clock)
    return Subject(sk, advance=lambda s: clock.advance(int(s * 1e9)))


SKELETON = [("sim", _sim_skeleton)]

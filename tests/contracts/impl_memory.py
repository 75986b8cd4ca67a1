"""The in-memory reference devices go through every contract suite."""
from teleimpedance.hal_sim import memory

from .harness import Subject

HAND = [("memory", lambda: Subject(memory.MemoryHand()))]
EMG = [("memory", lambda: Subject(memory.MemoryEmg()))]
STYLUS = [("memory", lambda: Subject(memory.MemoryStylus()))]
GLOVE = [("memory", lambda: Subject(memory.MemoryGlove()))]
ARM = [("memory", lambda: Subject(memory.MemoryArm()))]

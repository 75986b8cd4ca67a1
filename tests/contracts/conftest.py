"""Fixtures that parametrise each contract suite over every implementation listed by ``impl_*`` modules."""

from __future__ import annotations

import pytest

from .harness import implementations

_KIND_LISTS = {
    "hand_subject": "HAND",
    "emg_subject": "EMG",
    "stylus_subject": "STYLUS",
    "glove_subject": "GLOVE",
    "arm_subject": "ARM",
    "dual_arm_subject": "DUAL_ARM",
    "skeleton_subject": "SKELETON",
}


def pytest_generate_tests(metafunc):
    for fixture, listname in _KIND_LISTS.items():
        if fixture in metafunc.fixturenames:
            impls = implementations(listname)
            metafunc.parametrize(fixture, [f for _, f in impls], ids=[i for i, _ in impls], indirect=True)


def _subject(request):
    subject = request.param()
    yield subject
    try:
        if subject.device.state != "finalized":
            subject.device.finalize()
    finally:
        subject.cleanup()


for _name in _KIND_LISTS:
    globals()[_name] = pytest.fixture(_subject, name=_name)

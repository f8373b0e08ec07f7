import os

import pytest
import warp as wp

wp.config.log_level = wp.LOG_WARNING

SCENES = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scenes")


def scene_path(name: str) -> str:
    return os.path.join(SCENES, name)


def _devices():
    devs = ["cpu"]
    if wp.is_cuda_available():
        devs.append("cuda:0")
    return devs


@pytest.fixture(params=_devices())
def device(request):
    return request.param

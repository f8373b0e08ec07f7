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


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run the tests marked slow (big models, long runs)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: give --runslow to run it")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)


# The maximal solvers' lane kernel (kernels/step_lanes.py) builds for each scene's set of pair
# types, about 2 minutes from an empty cache on this 2-core machine since its box-box routine went
# into lanes (bench/RESULTS.md "Box-box and the broad phase in lanes"), in a background thread
# after the first step. Outside the modules that test the lanes and their memory, the maximal
# solvers step one world per thread unless a test asks for lanes (SolverConfig.lanes): every
# world's result is bitwise the same either way (tests/test_lanes.py checks it), and the suite
# does not build a lane kernel per test scene.
_LANE_MODULES = ("test_lanes.py", "test_memory.py")


@pytest.fixture(autouse=True)
def _maximal_lanes_where_tested(request, monkeypatch):
    if os.path.basename(str(request.node.fspath)) not in _LANE_MODULES:
        import warpphys.solver

        monkeypatch.setattr(warpphys.solver, "maximal_lane_min_worlds", lambda *args: 1 << 30)
    yield

"""A sweep on an existing distributed engine: Dask's distributed, on a
local cluster of worker processes that the test starts itself, gives the
numbers of one process, bit for bit (the library's results do not depend
on where or on how many threads they are computed; System, Solution and
the records pickle). python/venv.sh installs distributed: a missing one
under python/test.sh is a failure of the set-up."""

import os

import pytest

import voi

try:
    from distributed import Client, LocalCluster
except ImportError:  # pragma: no cover - the set-up's failure, below
    if os.environ.get("VOI_TEST_SH"):
        raise
    pytest.skip("distributed is not installed (python/venv.sh installs it)", allow_module_level=True)

POLICIES = ["optimal", "voip", "aoi", "periodic:3"]


@pytest.fixture(scope="module")
def client():
    # Two worker processes of one thread each (spawned interpreters: the
    # objects cross a process boundary both ways), no dashboard.
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster, Client(cluster) as c:
        yield c


def test_a_theta_sweep_on_a_dask_cluster_gives_the_serial_numbers(client):
    paper = voi.System.preset("paper")
    thetas = [0.03, 0.1, 0.2, 0.3]
    futures = client.map(voi.compare, [paper] * len(thetas), thetas, policies=POLICIES, grid=33, pure=False)
    remote = client.gather(futures)
    serial = [voi.compare(paper, t, policies=POLICIES, grid=33) for t in thetas]
    assert [list(r) for r in remote] == [list(r) for r in serial]
    # The work ran on the workers, in other processes.
    pids = set(client.run(os.getpid).values())
    assert len(pids) == 2 and os.getpid() not in pids


def test_a_plant_sweep_on_a_dask_cluster_gives_the_serial_solutions(client):
    plants = [voi.System.preset(name) for name in ("paper", "double_integrator")]
    futures = client.map(voi.solve, plants, [0.3] * len(plants), grid=33, tables=False, pure=False)
    remote = client.gather(futures)
    for s, sol in zip(plants, remote):
        ref = voi.solve(s, 0.3, grid=33, tables=False)
        assert (sol.optimal_cost, sol.optimal_rate, sol.optimal_mse) == (
            ref.optimal_cost,
            ref.optimal_rate,
            ref.optimal_mse,
        )
    # Monte Carlo too: the same seed gives the same record anywhere.
    sims = client.gather(client.map(voi.simulate, plants, ["voip"] * 2, theta=0.3, trials=200, seed=3, pure=False))
    assert sims == [voi.simulate(s, "voip", theta=0.3, trials=200, seed=3) for s in plants]

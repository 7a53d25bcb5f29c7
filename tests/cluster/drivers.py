"""Drivers the Ray tests run inside the cluster's network namespace:
``python -m tests.cluster.drivers NAME ADDRESS ARG``; each prints its results as JSON."""

from __future__ import annotations

import json
import sys

from hcsf.tasks import map_tasks
from tests.cluster.task_fns import fails_on_three, logged_slow, seeded_sum


def main(name: str, address: str, arg: str) -> None:
    """Run driver ``name`` against the cluster at ``address``."""
    if name == "seeded":
        items = [(i, int(arg)) for i in range(12)]
        print(json.dumps(map_tasks(seeded_sum, items, ray_address=address)))
    elif name == "logged":
        items = [(i, arg) for i in range(6)]
        print(json.dumps(map_tasks(logged_slow, items, ray_address=address)))
    elif name == "failing":
        try:
            map_tasks(fails_on_three, list(range(int(arg))), ray_address=address)
        except ValueError as e:  # the task's own exception, as a local run raises it
            print(json.dumps([type(e).__name__, str(e)]))
    else:
        raise SystemExit(f"no driver {name!r}")


if __name__ == "__main__":
    main(*sys.argv[1:4])

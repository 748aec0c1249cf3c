"""Client-side cost of the airsim adapter at the paper's 640x480: RPC round trip, image decoding,
and a full step (teleport + Scene PNG + DepthPlanar float) against the loopback AirSim double.

The double renders on this machine too, so the step figure is an upper bound of the adapter's
own share; a real EmbodiedCity adds its render time and the network.
"""
import statistics
import sys
import time
from pathlib import Path

import msgpack
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "support")]

from airsim_server import FakeAirSim, task_world, write_published_tasks  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from avos_core.config import validate  # noqa: E402
from avos_core.tasks import load_task_file  # noqa: E402
from avos_core.types import Action  # noqa: E402
from avos_plugins.airsim import protocol as P  # noqa: E402
from avos_plugins.airsim.rpc import MsgpackRpcClient  # noqa: E402


def timed(fn, n):
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out) * 1000


def main() -> None:
    w, h = 640, 480
    depth = np.random.default_rng(0).uniform(1, 100, (h, w)).astype(np.float32)
    packed = msgpack.packb({"image_data_float": depth.ravel().tolist(), "width": w, "height": h, "compress": False,
                            "image_data_uint8": b"\x00"}, use_single_float=True)
    unpack = lambda: P.decode_float(msgpack.unpackb(packed, raw=False), "DepthPlanar")  # noqa: E731
    print(f"DepthPlanar {w}x{h} float response: {len(packed) / 1e6:.2f} MB on the wire, "
          f"unpack + decode {timed(unpack, 10):.1f} ms (median of 10)")
    with FakeAirSim(width=w, height=h, world=task_world) as srv:
        with MsgpackRpcClient("127.0.0.1", srv.port) as c:
            c.call("ping")
            print(f"ping round trip over loopback: {timed(lambda: c.call('ping'), 200):.3f} ms (median of 200)")
        tasks = load_task_file(write_published_tasks(Path("/tmp/avos_bench_airsim"))).tasks
        node = OmegaConf.load(ROOT / "conf/simulator/airsim.yaml")
        node.port, node.settle_s = srv.port, 0.0
        cls, cfg = validate("simulator", node, "simulator")
        sim = cls(cfg)
        sim.reset(sim.prepare_task(tasks[0]))
        moves = iter([Action.TURN_LEFT, Action.TURN_RIGHT] * 50)
        print(f"step (teleport + Scene PNG + DepthPlanar) at {w}x{h}: {timed(lambda: sim.step(next(moves)), 20):.1f} ms "
              f"(median of 20, the double's own rendering and PNG encoding included)")
        sim.close()


if __name__ == "__main__":
    main()

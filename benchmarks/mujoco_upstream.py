"""Benchmark: four places where MuJoCo itself grows quadratically with the number of bodies, on minimal models
without mjnav (the reproductions for an upstream report, docs/performance.md "Building the model"). Prints a table.

    python benchmarks/mujoco_upstream.py [--sizes 500 1000 2000 4000] [--write DIR]

Each model is N free spheres on a plane (a free joint and one geom each; `--write` saves the MJCF of the largest):
  compile      `MjSpec.compile()`: `mj_setConst` (engine_setconst.c, set0) computes body_invweight0,
               dof_invweight0 and actuator_acc0 with one dense solve over all nv dofs per body, joint and
               actuator, O(nbody nv), though each body moves only the dofs of its own tree;
  parse        `MjSpec.from_string` of the same model with a default class per body (as `attach` makes them):
               a class is looked up among all classes;
  attach       N child specs attached one by one, each `attach` rebuilding the parent's lists;
  stack        the arena `mj_collision` takes (maxuse_stack after one step): two int buffers sized for every
               pair of bodies, nbody (nbody - 1) / 2 each, used or not. MuJoCo's default arena,
               40 bytes x (nv + 500)^2, is far larger still: with it the model of 8000 spheres cannot be
               allocated ("Could not allocate memory"), so every model here sets <size memory>.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import mujoco
from tabulate import tabulate


def spheres(n: int, classes: bool = False) -> str:
    side = max(1, int(n**0.5))
    defaults = "".join(f'<default class="c{i}"><geom size="0.1"/></default>' for i in range(n)) if classes else ""
    geom = [f'class="c{i}"' if classes else 'size="0.1"' for i in range(n)]
    bodies = "".join(f'<body pos="{i % side} {i // side} 0.1"><freejoint/><geom {geom[i]}/></body>' for i in range(n))
    memory = f'<size memory="{64 * n * n + (64 << 20)}"/>'
    return (f'<mujoco>{memory}<default>{defaults}</default><worldbody><geom type="plane" size="0 0 1"/>'
            f"{bodies}</worldbody></mujoco>")


def timed(action) -> tuple[float, object]:  # type: ignore[no-untyped-def]
    started = time.perf_counter()
    value = action()
    return time.perf_counter() - started, value


def attach_seconds(n: int) -> float:
    parent = mujoco.MjSpec()
    parent.memory = 64 * n * n + (64 << 20)
    children = []
    for _ in range(n):
        child = mujoco.MjSpec()
        child.worldbody.add_body(name="b").add_geom(size=[0.1, 0, 0])
        children.append(child)
    started = time.perf_counter()
    for i, child in enumerate(children):
        parent.attach(child, frame=parent.worldbody.add_frame(pos=[i, 0, 0.1]), prefix=f"r{i}/")
    return time.perf_counter() - started


def row(n: int) -> dict[str, object]:
    plain = mujoco.MjSpec.from_string(spheres(n))
    compile_s, model = timed(plain.compile)
    parse_s, _ = timed(lambda: mujoco.MjSpec.from_string(spheres(n)))
    parse_classes_s, _ = timed(lambda: mujoco.MjSpec.from_string(spheres(n, classes=True)))
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data)
    return {"bodies": n, "compile_s": round(compile_s, 3), "parse_s": round(parse_s, 3),
            "parse_with_classes_s": round(parse_classes_s, 3), "attach_one_by_one_s": round(attach_seconds(n), 3),
            "collision_stack_mb": round(data.maxuse_stack / 2**20, 2),
            "4_nbody^2_mb": round(4 * model.nbody**2 / 2**20, 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[500, 1000, 2000, 4000])
    parser.add_argument("--write", type=Path, help="directory for the MJCF of the largest size")
    args = parser.parse_args()
    print(f"MuJoCo {mujoco.__version__}, N free spheres on a plane:")
    print(tabulate([row(n) for n in args.sizes], headers="keys", tablefmt="github"))
    if args.write:
        args.write.mkdir(parents=True, exist_ok=True)
        path = args.write / f"spheres_{max(args.sizes)}.xml"
        path.write_text(spheres(max(args.sizes)))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""USD load time: a 1,000-body stage through ``warpphys.usd.load_usd`` (issue 10: under 2 s).

The stage is written here with pxr: 100 chains of 10 links (boxes, spheres, capsules and convex
hull meshes in turn, 1000 kg/m^3 so every mass comes from the collider geometry), each link
hinged to the one before (revolute joints with limits and an angular drive), the first fixed to
nothing (a floating base), over a ground plane, with a physics material and a PhysX attribute on
every body (listed as ignored in the report). Times, best of ``--repeat``: opening and reading the
stage into a Builder (``builder_from_usd``), and the whole ``load_usd`` (that plus ``finalize``:
candidate pairs, hulls, device arrays) for 1 world.

    python bench/usd_load.py [--bodies 1000] [--links 10] [--repeat 3] [--format usda|usdc]
"""

from __future__ import annotations

import argparse
import datetime
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from common import machine  # noqa: E402


def write_stage(path: str, bodies: int, links: int) -> None:
    from pxr import Gf, Sdf, Usd, UsdGeom, UsdPhysics, UsdShade

    st = Usd.Stage.CreateNew(path)
    UsdGeom.SetStageMetersPerUnit(st, 1.0)
    UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.z)
    UsdPhysics.Scene.Define(st, "/scene")
    mat = UsdShade.Material.Define(st, "/mat")
    m = UsdPhysics.MaterialAPI.Apply(mat.GetPrim())
    m.CreateDynamicFrictionAttr(0.6)
    m.CreateStaticFrictionAttr(0.6)
    world = UsdGeom.Xform.Define(st, "/World")
    UsdShade.MaterialBindingAPI.Apply(world.GetPrim()).Bind(
        mat, UsdShade.Tokens.weakerThanDescendants, "physics"
    )
    floor = UsdGeom.Plane.Define(st, "/World/floor")
    UsdPhysics.CollisionAPI.Apply(floor.GetPrim())
    hull_pts = [(0.05, 0, 0), (-0.05, 0, 0), (0, 0.05, 0), (0, -0.05, 0), (0, 0, 0.06), (0, 0, -0.06)]
    chains = bodies // links
    for c in range(chains):
        x, y = 0.5 * (c % 10), 0.5 * (c // 10)
        prev = None
        for k in range(links):
            path_b = f"/World/chain{c}/link{k}"
            b = UsdGeom.Xform.Define(st, path_b)
            b.AddTranslateOp().Set(Gf.Vec3d(x, y, 1.0 + 0.15 * k))
            UsdPhysics.RigidBodyAPI.Apply(b.GetPrim())
            b.GetPrim().CreateAttribute("physxRigidBody:linearDamping", Sdf.ValueTypeNames.Float).Set(0.1)
            kind = k % 4
            if kind == 0:
                g = UsdGeom.Cube.Define(st, path_b + "/geom")
                g.GetSizeAttr().Set(0.1)
            elif kind == 1:
                g = UsdGeom.Sphere.Define(st, path_b + "/geom")
                g.GetRadiusAttr().Set(0.05)
            elif kind == 2:
                g = UsdGeom.Capsule.Define(st, path_b + "/geom")
                g.GetRadiusAttr().Set(0.03)
                g.GetHeightAttr().Set(0.06)
                g.GetAxisAttr().Set("X")
            else:
                g = UsdGeom.Mesh.Define(st, path_b + "/geom")
                g.GetPointsAttr().Set([Gf.Vec3f(*p) for p in hull_pts])
                UsdPhysics.MeshCollisionAPI.Apply(g.GetPrim()).CreateApproximationAttr("convexHull")
            UsdPhysics.CollisionAPI.Apply(g.GetPrim())
            if prev is not None:
                j = UsdPhysics.RevoluteJoint.Define(st, f"/World/chain{c}/joint{k}")
                j.CreateBody0Rel().SetTargets([prev])
                j.CreateBody1Rel().SetTargets([path_b])
                j.CreateAxisAttr("Y")
                j.CreateLocalPos0Attr(Gf.Vec3f(0, 0, 0.075))
                j.CreateLocalPos1Attr(Gf.Vec3f(0, 0, -0.075))
                j.CreateLowerLimitAttr(-45.0)
                j.CreateUpperLimitAttr(45.0)
                d = UsdPhysics.DriveAPI.Apply(j.GetPrim(), "angular")
                d.CreateStiffnessAttr(0.1)
                d.CreateDampingAttr(0.01)
            prev = path_b
    st.Save()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bodies", type=int, default=1000)
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--format", choices=["usda", "usdc"], default="usda")
    args = ap.parse_args(argv)
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    wp.init()
    from warpphys.usd import builder_from_usd, load_usd

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"bodies{args.bodies}.{args.format}")
        t0 = time.perf_counter()
        write_stage(path, args.bodies, args.links)
        write_s = time.perf_counter() - t0
        parse, full = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            builder_from_usd(path)
            parse.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            model, report = load_usd(path, 1, "cpu")
            full.append(time.perf_counter() - t0)
        c = report.counts()
    print(f"# {datetime.date.today()} {machine()}")
    print(
        f"stage: {model.body_count} bodies, {model.joint_count} joints, {len(model.shapes)} shapes,"
        f" {len(model.shape_pairs)} candidate pairs, {len(report)} report items"
        f" ({', '.join(f'{n} {s.value}' for s, n in c.items())}); written in {write_s:.2f} s ({args.format})"
    )
    print(f"builder_from_usd (open + read): best {min(parse):.3f} s of {args.repeat}")
    print(f"load_usd (+ finalize, 1 world): best {min(full):.3f} s of {args.repeat}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

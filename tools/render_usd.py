"""Draw an exported USD run headless from what the file holds: side views and an oblique 3D view.

python tools/render_usd.py FILE.usdc PREFIX TITLE  ->  PREFIX_side.png, PREFIX_3d.png
"""

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection
from mpl_toolkits.mplot3d.art3d import Poly3DCollection
from pxr import Usd, UsdGeom

path, out, title = sys.argv[1], sys.argv[2], sys.argv[3]
stage = Usd.Stage.Open(path)
end, fps = int(stage.GetEndTimeCode()), stage.GetTimeCodesPerSecond()
root = stage.GetPrimAtPath("/World/world_0")
cubes = [p for p in Usd.PrimRange(root) if p.IsA(UsdGeom.Cube)]
tiles = [UsdGeom.Mesh(p) for p in Usd.PrimRange(root) if p.IsA(UsdGeom.Mesh)]
cache = UsdGeom.XformCache()
CORNERS = np.array([[x, y, z, 1.0] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
FACES = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4], [1, 3, 7, 5]]


def boxes(t):
    """World-frame corners (8, 3) of every Cube at time code t, through the USD transform stack."""
    cache.SetTime(t)
    return [(CORNERS @ np.array(cache.GetLocalToWorldTransform(c)))[:, :3] for c in cubes]


def soil(t):
    """Every tile's points (n, 3), flattened displayColor (n, 3) and quads (faces, 4) at time code t."""
    pts, cols, quads, base = [], [], [], 0
    for m in tiles:
        p = np.asarray(m.GetPointsAttr().Get(t))
        pts.append(p)
        cols.append(np.asarray(m.GetDisplayColorPrimvar().ComputeFlattened(t)))
        quads.append(np.asarray(m.GetFaceVertexIndicesAttr().Get()).reshape(-1, 4) + base)
        base += len(p)
    return np.concatenate(pts), np.concatenate(cols), np.concatenate(quads)


def row_profile(pts, y):
    row = np.abs(pts[:, 1] - y) < 1e-4
    order = np.argsort(pts[row, 0])
    return pts[row, 0][order], pts[row, 2][order]


def side_views():
    frames = [int(f) for f in np.linspace(0, end, 6).round()]
    fig, axes = plt.subplots(1, len(frames), figsize=(2.3 * len(frames), 3.6), sharey=True)
    for ax, t in zip(axes, frames):
        pts = soil(t)[0]
        x, z = row_profile(pts, 0.07)
        ax.fill_between(x, z, -0.25, color="peru", alpha=0.5, lw=0)
        ax.plot(*row_profile(pts, -0.07), color="saddlebrown", lw=0.8, ls="--")
        corners = boxes(t)
        ax.add_collection(
            PolyCollection([c[f][:, [0, 2]] for c in corners for f in FACES], facecolor="0.8", edgecolor="k", lw=0.3)
        )
        cx = np.mean([c[:, 0].mean() for c in corners])
        ax.set_xlim(cx - 0.35, cx + 0.35)
        ax.set_ylim(-0.25, 0.85)
        ax.set_aspect("equal")
        ax.set_title(f"frame {t} (t = {t / fps:.2f} s)", fontsize=8)
        ax.set_xlabel("x [m]", fontsize=8)
    axes[0].set_ylabel("z [m]")
    fig.suptitle(
        f"{title}, read back from the USD file: body Cubes; soil Mesh rows at y = +0.07 m (filled, left foot)"
        " and -0.07 m (dashed, right foot)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(f"{out}_side.png", dpi=120)
    plt.close(fig)


def oblique_view(t):
    pts, cols, quads = soil(t)
    near = (pts[quads, 0].mean(axis=1) > -0.35) & (pts[quads, 0].mean(axis=1) < 0.6)
    fig = plt.figure(figsize=(9, 6))
    ax = fig.add_subplot(projection="3d")
    body_faces = [c[f] for c in boxes(t) for f in FACES]  # one collection: matplotlib depth-sorts its polygons
    polygons = list(pts[quads[near]]) + body_faces
    colours = list(cols[quads[near]].mean(axis=1)) + [(0.75, 0.75, 0.78)] * len(body_faces)
    edges = ["none"] * int(near.sum()) + ["k"] * len(body_faces)
    ax.add_collection3d(Poly3DCollection(polygons, facecolors=colours, edgecolors=edges, linewidths=0.4))
    ax.set_xlim(-0.35, 0.6)
    ax.set_ylim(-0.3, 0.3)
    ax.set_zlim(-0.2, 0.6)
    ax.set_box_aspect((0.95, 0.6, 0.8))
    ax.view_init(elev=45, azim=-60)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(
        f"{title}, USD frame {t} (t = {t / fps:.2f} s):\n"
        "soil Mesh tiles in their displayColor (darker = deeper), body Cubes",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(f"{out}_3d.png", dpi=120)
    plt.close(fig)


side_views()
oblique_view(int(round(0.6 * end)))
print(f"{end + 1} frames, {len(tiles)} tiles")

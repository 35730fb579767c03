"""Registers and stack frame per SCM kernel on a CUDA architecture, without a GPU (NVRTC only).

    python tools/kernel_registers.py [--arch 90] [--block-dim 32]

The node kernels are bound by the latency of their memory reads, so the number of warps an SM can hold
(set by registers per thread) matters; a stack frame means spills or a local array (the mesh ray query's
BVH stack). Compiles every overload the terrain launches: both geometries, and for ``load_nodes`` both
patch types and both bulldozing types.
"""

import argparse
import os
import struct
import tempfile

import warp as wp
from warp._src import build, context

from warpbiped.kernels import scm
from warpbiped.soil import terrain

EIATTR_REGCOUNT = 0x2F
EIATTR_FRAME_SIZE = 0x11


def kernel_attributes(cubin: bytes) -> dict[str, dict[str, int]]:
    """Per kernel symbol: ``registers`` and ``frame`` bytes, from the cubin's ``.nv.info`` section."""
    shoff = struct.unpack_from("<Q", cubin, 0x28)[0]
    shentsize, shnum = struct.unpack_from("<HH", cubin, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", cubin, shoff + k * shentsize) for k in range(shnum)]
    symtab = next(s for s in sections if s[1] == 2)  # SHT_SYMTAB
    strings = sections[symtab[6]]

    def symbol(index: int) -> str:
        name_offset = struct.unpack_from("<I", cubin, symtab[4] + 24 * index)[0]
        start = strings[4] + name_offset
        return cubin[start : cubin.index(b"\0", start)].decode()

    out: dict[str, dict[str, int]] = {}
    names = sections[struct.unpack_from("<H", cubin, 0x3E)[0]]
    for s in sections:
        name_start = names[4] + s[0]
        if cubin[name_start : cubin.index(b"\0", name_start)] != b".nv.info":
            continue
        offset, end = s[4], s[4] + s[5]
        while offset < end:
            form, attribute = cubin[offset], cubin[offset + 1]
            if form == 4:  # EIFMT_SVAL: size, then (symbol, value)
                size = struct.unpack_from("<H", cubin, offset + 2)[0]
                sym, value = struct.unpack_from("<II", cubin, offset + 4)
                key = {EIATTR_REGCOUNT: "registers", EIATTR_FRAME_SIZE: "frame"}.get(attribute)
                if key:
                    out.setdefault(symbol(sym), {})[key] = value
                offset += 4 + size
            else:
                offset += 2 if form == 1 else 4
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--arch", type=int, default=90, help="compute capability x 10 (90: H100/H200)")
    parser.add_argument("--block-dim", type=int, default=terrain.BLOCK_DIM)
    args = parser.parse_args()
    wp.init()
    overloads = {}
    for geometry in (scm.ShapeGeometry, scm.MeshGeometry):
        overloads[f"seed_patch_labels[{geometry.key}]"] = wp.overload(scm.seed_patch_labels, {"geometry": geometry})
        for patches in (scm.NoPatches, scm.ContactPatches):
            for dozing in (scm.NoBulldozing, scm.Bulldozing):
                kernel = wp.overload(scm.load_nodes, {"geometry": geometry, "patches": patches, "bulldozing": dozing})
                overloads[f"load_nodes[{geometry.key}, {patches.key}, {dozing.key}]"] = kernel
    module = scm.load_nodes.module
    options = dict(module.options, block_dim=args.block_dim)
    source = context.ModuleBuilder(module, options).codegen("cuda")
    with tempfile.TemporaryDirectory() as folder:
        cu, cubin = os.path.join(folder, "scm.cu"), os.path.join(folder, "scm.cubin")
        with open(cu, "w") as f:
            f.write(source)
        build.build_cuda(
            cu,
            args.arch,
            cubin,
            pch_dir=None,
            config="release",
            use_precompiled_headers=False,
            fast_math=options["fast_math"],
        )
        with open(cubin, "rb") as f:
            attributes = kernel_attributes(f.read())
    named = {kernel.get_mangled_name(): label for label, kernel in overloads.items()}
    print(f"sm_{args.arch}, block_dim {args.block_dim}")
    print(f"{'kernel':72s} {'registers':>9s} {'stack B':>8s}")
    for symbol, values in sorted(attributes.items()):
        if not symbol.endswith("_cuda_kernel_forward"):
            continue
        base = symbol.removesuffix("_cuda_kernel_forward")
        label = named.get(base, base.rsplit("_", 1)[0])
        print(f"{label:72s} {values.get('registers', 0):9d} {values.get('frame', 0):8d}")


if __name__ == "__main__":
    main()

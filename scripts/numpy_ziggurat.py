#!/usr/bin/env python3
"""Writes envs/src/numpy_ziggurat.h from numpy's own tables, so that our standard normals are numpy's bits.

  python3 scripts/numpy_ziggurat.py NUMPY_SOURCE/numpy/random/src/distributions/ziggurat_constants.h

The tables (ki_double, wi_double, fi_double: 256 layers of the ziggurat for the normal density) and the
tail constants have not changed since numpy 1.17 (numpy commit caccd283, 2019)."""
import re
import sys

HEADER = """// The ziggurat tables of numpy's Generator.standard_normal (numpy/random/src/distributions/
// ziggurat_constants.h, unchanged since numpy 1.17): 256 layers of Marsaglia and Tsang's
// ziggurat for the normal density. The numbers are numpy's own, so that our normals are its bits.
// Written by scripts/numpy_ziggurat.py from that file; not edited by hand.
#pragma once
#include <cstdint>

namespace ddpg::numpy_ziggurat {
"""


def table(src, name):
    m = re.search(r"static const (\w+) " + name + r"\[\] = \{(.*?)\};", src, re.S)
    values = [v.strip() for v in m.group(2).replace("\n", " ").split(",") if v.strip()]
    assert len(values) == 256, (name, len(values))
    return "std::uint64_t" if m.group(1) == "uint64_t" else "double", values


def main():
    src = open(sys.argv[1]).read()
    out = [HEADER]
    for name in ("ki_double", "wi_double", "fi_double"):
        ctype, values = table(src, name)
        out.append(f"inline constexpr {ctype} {name}[256] = {{")
        out += ["    " + ", ".join(values[i:i + 4]) + "," for i in range(0, 256, 4)]
        out.append("};\n")
    r = re.search(r"ziggurat_nor_r = ([0-9.e+-]+);", src).group(1)
    inv = re.search(r"ziggurat_nor_inv_r =\s*([0-9.e+-]+);", src).group(1)
    out.append(f"inline constexpr double nor_r = {r};")
    out.append(f"inline constexpr double nor_inv_r = {inv};\n")
    out.append("}  // namespace ddpg::numpy_ziggurat")
    sys.stdout.write("\n".join(out) + "\n")


if __name__ == "__main__":
    main()

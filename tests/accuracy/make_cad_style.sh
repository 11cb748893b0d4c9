#!/bin/bash
# make_cad_style.sh OUTDIR [blendseg-cad-style flags...]
#
# Builds raw-CAD-style stand-ins (see cad_style.cc) of the ten base GT parts
# at two sizes, 800 and 3000 faces (about 2 % and 8 % of the ~40k-face iso
# meshes): OUTDIR/<part>_cad800.{ply,json} and <part>_cad3000.{ply,json}.
# The json is the part's GT json with the counts made true for the new mesh
# (`faces`, `vertices`, each patch's `mesh_faces`), `style` "cad" and
# `tessellation` saying how it was made; patches, params and blends are
# unchanged, so evaluate.py scores the stand-in with the same ground truth.
# Extra flags go to every blendseg-cad-style call (e.g. --deflection 0.05).
# The tool's measurements, one json line per mesh, go to OUTDIR/cad_style.jsonl.
#
# Environment: BUILD (build dir holding bin/blendseg-cad-style; default
# <repo>/build), GT (ground-truth dir; default <repo>/../shared/data/gt),
# PYTHON (default /usr/bin/python3, which has numpy).
set -euo pipefail

if [ $# -lt 1 ] || [ "${1:0:1}" = "-" ]; then
  echo "usage: $0 OUTDIR [blendseg-cad-style flags...]" >&2
  exit 2
fi
out=$1
shift
repo=$(cd "$(dirname "$0")/../.." && pwd)
build=${BUILD:-$repo/build}
gt=${GT:-$repo/../shared/data/gt}
python=${PYTHON:-/usr/bin/python3}
tool=$build/bin/blendseg-cad-style
[ -x "$tool" ] || { echo "error: $tool missing (cmake --build $build --target blendseg-cad-style)" >&2; exit 1; }
[ -d "$gt" ] || { echo "error: ground truth $gt missing" >&2; exit 1; }

parts="rounded_block bracket boss_plate flange cone_shaft dome_block variable_fillet chamfer_block rib_plate elbow_pipe"
sizes="800 3000"
mkdir -p "$out"
stats=$out/cad_style.jsonl
: > "$stats"

for part in $parts; do
  for n in $sizes; do
    name=${part}_cad$n
    "$tool" "$gt/$part.ply" "$out/$name.ply" --faces "$n" "$@" >> "$stats"
    # The GT json with its counts made true for the decimated mesh.
    "$python" - "$gt/$part.json" "$out/$name.ply" "$out/$name.json" "$n" "$*" <<'EOF'
import json, sys
import numpy as np
src, ply, dst, target, flags = sys.argv[1:6]
meta = json.load(open(src))
data = open(ply, 'rb').read()
end = data.index(b'end_header\n') + len(b'end_header\n')
header = data[:end].decode().split('\n')
nv = int(next(l for l in header if l.startswith('element vertex')).split()[2])
nf = int(next(l for l in header if l.startswith('element face')).split()[2])
faces = np.frombuffer(data, np.dtype([('n', 'u1'), ('v', '<i4', 3), ('patch', '<i4')]),
                      count=nf, offset=end + 12 * nv)
counts = np.bincount(faces['patch'], minlength=max(p['id'] for p in meta['patches']) + 1)
meta['tessellation'] = {
    'method': 'blendseg-cad-style: edge collapse of the iso mesh onto its own vertices',
    'source': meta['name'] + '.ply', 'source_faces': meta['faces'],
    'target_faces': int(target), 'flags': flags}
meta['name'] = dst.rsplit('/', 1)[-1][:-len('.json')]
meta['style'] = 'cad'
meta['faces'], meta['vertices'] = nf, nv
for p in meta['patches']:
    p['mesh_faces'] = int(counts[p['id']])
json.dump(meta, open(dst, 'w'), indent=1)
EOF
  done
done

"$python" - "$stats" <<'EOF'
import json, sys
print('%-24s %6s %6s %8s %7s %7s %8s %8s' % ('mesh', 'faces', 'target', 'skeleton', 'lt5deg', 'planar',
                                            'dev_max', 'dev_mean'))
for line in open(sys.argv[1]):
    s = json.loads(line)
    name = s['out'].rsplit('/', 1)[-1][:-4]
    print('%-24s %6d %6d %8d %7.3f %7.3f %8.4f %8.4f' % (
        name, s['faces'], s['target_faces'], s['skeleton_faces'], s['lt5deg_share'],
        s['lt5deg_share_planar'], s['dev_max'], s['dev_mean']))
EOF

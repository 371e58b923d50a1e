#!/usr/bin/env python3
"""Merge a new bench run (results.csv, points.csv against a new reference) with
the rows of an older run that were not rerun: their errors are recomputed
from their per-point values (older points.csv) against the new reference.
Rows with no per-point values keep their old errors. Usage:
merge_results.py NEW_DIR[,NEW_DIR...] OLD_DIR OUT_DIR [--rename-adaptive]
(--rename-adaptive: the old hierarchical-adaptive rows are the re-meshing
loop's, as before the variation passes, and become hierarchical-remesh)."""
import csv, math, sys
new_dirs, old_dir, out_dir = sys.argv[1].split(','), sys.argv[2], sys.argv[3]
rows, pts_cols, ref = [], {}, None
base = None
for d in new_dirs:
    # A case in several runs: the first run named keeps it.
    seen = {(x['method'], x['label']) for x in rows}
    r = [x for x in csv.DictReader(open(f'{d}/results.csv')) if (x['method'], x['label']) not in seen]
    rows += r
    p = list(csv.DictReader(open(f'{d}/points.csv')))
    if base is None:
        base = p
    for c in p[0].keys():
        if ':' in c and c not in pts_cols: pts_cols[c] = [x[c] for x in p]
ref = [float(x['reference']) for x in base]
mean = sum(ref) / len(ref)
def errors(values, surfaces):
    sq = lsq = worst = 0; diffs = []; surf = {}
    n = len(ref)
    for k, v in enumerate(values):
        if v in ('', 'nan'): continue
        d = abs(float(v) - ref[k]); e = d / mean
        sq += e * e; lsq += (d / max(mean, ref[k])) ** 2; worst = max(worst, e); diffs.append(d)
        s = surf.setdefault(surfaces[k], [0, 0]); s[0] += e * e; s[1] += 1
    med = lambda v: sorted(v)[len(v) // 2] if v else 0
    typical = med(ref)
    return {'rms_rel_error': f'{math.sqrt(sq / n):.6g}', 'max_rel_error': f'{worst:.6g}',
            'median_rel_error': f'{(med(diffs) / typical if typical > 0 else 0):.6g}',
            'rms_local_error': f'{math.sqrt(lsq / n):.6g}',
            'surface_rms_rel_error': ';'.join(f'{k}={math.sqrt(a / b):.6g}' for k, (a, b) in sorted(surf.items()))}
have = {(r['method'], r['label']) for r in rows}
old = list(csv.DictReader(open(f'{old_dir}/results.csv')))
oldp = list(csv.DictReader(open(f'{old_dir}/points.csv')))
assert all(abs(float(a['x']) - float(b['x'])) < 1e-4 for a, b in zip(oldp, base)), 'points differ'
surfaces = [x['surface'] for x in base]
fields = list(csv.DictReader(open(f'{new_dirs[0]}/results.csv')).fieldnames)
for r in old:
    key = f"{r['method']}:{r['label']}"
    rename = '--rename-adaptive' in sys.argv and r['method'] == 'hierarchical-adaptive'
    method = 'hierarchical-remesh' if rename else r['method']
    if (method, r['label']) in have: continue
    r = dict(r); r['method'] = method
    if key in oldp[0]:
        vals = [x[key] for x in oldp]
        r.update(errors(vals, surfaces))
        pts_cols[f"{method}:{r['label']}"] = vals
    elif 'rms_local_error' in fields and not r.get('rms_local_error'):
        r['rms_local_error'] = ''
    rows.append(r)
order = ['raytrace', 'analytic', 'hemicube-64', 'hierarchical', 'adaptive', 'hierarchical-adaptive',
         'hierarchical-remesh', 'hierarchical-receivers']
rows.sort(key=lambda r: order.index(r['method']) if r['method'] in order else len(order))
with open(f'{out_dir}/results.csv', 'w', newline='') as f:
    w = csv.DictWriter(f, fieldnames=fields, extrasaction='ignore'); w.writeheader(); w.writerows(rows)
head = [c for c in base[0].keys() if ':' not in c]
cols = [c for r in rows for c in (f"{r['method']}:{r['label']}", f"{r['method']}:{r['label']}:smooth")
        if c in pts_cols]
with open(f'{out_dir}/points.csv', 'w', newline='') as f:
    w = csv.writer(f); w.writerow(head + cols)
    for k, x in enumerate(base): w.writerow([x[c] for c in head] + [pts_cols[c][k] for c in cols])
for r in rows:
    print(f"{r['method']:24s} {r['label']:14s} {r['patches']:>8s} {r['links']:>10s} {float(r['total_s']):8.2f} "
          f"rms {float(r['rms_rel_error']):.4f} local {r.get('rms_local_error') or '-'}")

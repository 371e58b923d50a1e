#!/usr/bin/env python3
"""Error against time (log-log SVG) from a bench results.csv, one polyline per
method: the plot `radiosity bench` writes, for results merged from several
runs (bench/merge_results.py). Usage: plot_results.py results.csv out.svg
TITLE [local]  (local: the local RMS error instead of the mean-relative one).
The smooth shading's error (smooth_* columns) where a row has it; rows from
runs before it was scored plot their patch values' error, as curves marked
'(flat)'."""
import csv, math, sys
rows = list(csv.DictReader(open(sys.argv[1])))
column = 'rms_local_error' if len(sys.argv) > 4 and sys.argv[4] == 'local' else 'rms_rel_error'
curves = {}
for r in rows:
    smooth = r.get('smooth_' + column)
    value = smooth or r.get(column)
    if value:
        # A curve per method, and per tolerance where its labels name one
        # beside the budget (`bench --adaptive-epsilon`).
        extra = [w for w in r['label'].split() if w.startswith('eps=')]
        key = r['method'] + (' ' + extra[0] if extra and ' ' in r['label'] else '')
        key += '' if smooth else ' (flat)'
        curves.setdefault(key, []).append((float(r['total_s']), float(value), r['label']))
W, H, L, B = 720, 480, 70, 50
ts = [p[0] for c in curves.values() for p in c]; es = [p[1] for c in curves.values() for p in c]
t0, t1 = math.log10(min(ts)) - 0.1, math.log10(max(ts)) + 0.1
e0, e1 = math.log10(min(es)) - 0.1, math.log10(max(es)) + 0.1
X = lambda t: L + (math.log10(t) - t0) / (t1 - t0) * (W - L - 20)
Y = lambda e: H - B - (math.log10(e) - e0) / (e1 - e0) * (H - B - 30)
colours = ['#1f77b4', '#d62728', '#2ca02c', '#9467bd', '#ff7f0e', '#8c564b', '#e377c2', '#7f7f7f', '#17becf', '#bcbd22']
out = [f"<svg xmlns='http://www.w3.org/2000/svg' width='{W}' height='{H}' font-family='sans-serif' font-size='11'>",
       "<rect width='100%' height='100%' fill='white'/>",
       f"<text x='{W/2}' y='16' text-anchor='middle' font-size='13'>{sys.argv[3]}</text>",
       f"<text x='{W/2}' y='{H-10}' text-anchor='middle'>time (s, log)</text>",
       f"<text x='14' y='{H/2}' transform='rotate(-90 14 {H/2})' text-anchor='middle'>{column.replace('_', ' ')}, smooth shading (log)</text>",
       f"<rect x='{L}' y='30' width='{W-L-20}' height='{H-B-30}' fill='none' stroke='black'/>"]
for k in range(math.floor(t0), math.ceil(t1) + 1):
    if t0 <= k <= t1:
        out.append(f"<text x='{X(10**k)}' y='{H-B+14}' text-anchor='middle'>{10**k:g}</text>")
for k in range(math.floor(e0), math.ceil(e1) + 1):
    for m in (1, 2, 5):
        v = m * 10**k
        if e0 <= math.log10(v) <= e1:
            out.append(f"<text x='{L-4}' y='{Y(v)+4}' text-anchor='end'>{100*v:g}%</text>")
for i, (method, pts) in enumerate(curves.items()):
    c = colours[i % len(colours)]; pts.sort()
    out.append(f"<polyline fill='none' stroke='{c}' stroke-width='1.5' points='" +
               ' '.join(f'{X(t):.1f},{Y(e):.1f}' for t, e, _ in pts) + "'/>")
    for t, e, label in pts:
        out.append(f"<circle cx='{X(t):.1f}' cy='{Y(e):.1f}' r='3' fill='{c}'><title>{method} {label}: {100*e:.2f}% in {t:.2f} s</title></circle>")
    out.append(f"<text x='{W-30}' y='{44+14*i}' text-anchor='end' fill='{c}'>{method}</text>")
out.append('</svg>')
open(sys.argv[2], 'w').write('\n'.join(out))

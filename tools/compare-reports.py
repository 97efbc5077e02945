#!/usr/bin/env python3
"""compare-reports.py NEW_DIR REF_DIR: are two report directories identical outside the timing columns?
Timing = wall_seconds, setup_seconds, any column ending _us, md table columns whose header has '(µs)', and
md lines mentioning wall time. Exit 1 on any difference."""
import csv, json, sys, os, re, filecmp
new, ref = sys.argv[1], sys.argv[2]
bad = 0
def timing(k): return k in ('wall_seconds', 'setup_seconds') or k.endswith('_us')
def say(m):
    global bad; bad += 1
    if bad < 40: print(m)
for root, _, files in os.walk(ref):
    for f in files:
        r = os.path.join(root, f); n = os.path.join(new, os.path.relpath(r, ref))
        if not os.path.exists(n): say(f'missing {n}'); continue
        if f.endswith('.csv'):
            a = list(csv.DictReader(open(r))); b = list(csv.DictReader(open(n)))
            if len(a) != len(b): say(f'{f}: {len(a)} vs {len(b)} rows'); continue
            if [k for k in a[0] if not timing(k)] != [k for k in b[0] if not timing(k)]: say(f'{f}: header differs')
            for i, (x, y) in enumerate(zip(a, b)):
                for k in x:
                    if not timing(k) and x.get(k) != y.get(k): say(f'{f} row {i} {k}: {x[k]} vs {y.get(k)}')
        elif f.endswith('.json'):
            def strip(o):
                if isinstance(o, dict): return {k: strip(v) for k, v in o.items() if not timing(k)}
                if isinstance(o, list): return [strip(v) for v in o]
                return o
            if strip(json.load(open(r))) != strip(json.load(open(n))): say(f'{f}: json differs')
        elif f.endswith('.md'):
            def norm(path):
                out = []; cols = []
                for line in open(path):
                    if 'wall' in line.lower() and 'time' in line.lower(): continue
                    if line.startswith('|'):
                        cells = line.rstrip('\n').split('|')
                        if any('µs' in c for c in cells): cols = [i for i, c in enumerate(cells) if 'µs' in c]
                        elif not set(line.strip()) <= set('|-: '):
                            for i in cols:
                                if i < len(cells): cells[i] = 'T'
                        line = '|'.join(cells) + '\n'
                    else: cols = [] if not line.strip() else cols
                    out.append(line)
                return out
            a, b = norm(r), norm(n)
            if a != b:
                for i, (x, y) in enumerate(zip(a, b)):
                    if x != y: say(f'{f} line {i+1}:\n  - {x.rstrip()}\n  + {y.rstrip()}'); break
                if len(a) != len(b): say(f'{f}: {len(a)} vs {len(b)} lines')
        else:
            if not filecmp.cmp(r, n, shallow=False): say(f'{f}: bytes differ')
print('IDENTICAL outside timing' if bad == 0 else f'{bad} differences'); sys.exit(1 if bad else 0)

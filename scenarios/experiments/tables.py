"""The run output of the experiments (cargo test --workspace --test experiments -- --ignored --nocapture
2> LOG) => the markdown tables of README.md, one per figure, with each variant's verdict on the paper's
claim. Run: python3 scenarios/experiments/tables.py LOG
"""
import re, sys, collections
log = open(sys.argv[1]).read()
blocks = re.findall(r'^(fig\S+): (.*?)\n((?:    .*\n)*)', log, flags=re.M)
runs = {}
for name, head, body in blocks:
    runs[name] = (head, body)
what = {}
import pathlib
for p in pathlib.Path(__file__).resolve().parent.glob('*.toml'):
    m = re.search(r'^description = "Experiment \S+: (.*)"', p.read_text(), flags=re.M)
    what[p.stem] = m.group(1)
def cell(line):
    m = re.search(r'settles into \|x\| ≤ \S+ at t = (\S+) s', line)
    if m: return f'{float(m.group(1)):.2f} s'
    if 'never settles' in line: return 'never'
    m = re.search(r'(?:max \|x\||min) over \[\S+, \S+\] s = (\S+)', line)
    if m: return m.group(1)
    return '?'
# ---- verdicts: does the variant show the paper's claim?
def nums(name):
    head, body = runs[name]
    out = []
    for l in body.splitlines():
        c = cell(l.strip())
        out.append(float('inf') if c == 'never' else float(c.split()[0]) if c != '?' else None)
    return out
def verdict(name):
    g = name.split('-')[0]
    if not runs[name][1].strip():
        return 'run diverged'
    v = nums(name)
    if g == 'fig06':
        ok = min(v[2], v[3]) > max(v[0], v[1])
        return 'Δλ after Δf: yes' if ok else 'Δλ before Δf: no'
    if g == 'fig08':
        a, b = sorted([v[4], v[5]])
        return f'one α {b / a:.1f}× slower: ' + ('yes' if b >= 2 * a else 'no (together)')
    if g == 'fig10b':
        twin = name.replace('fig10b', 'fig10a')
        a = nums(twin)[0]
        return f'Δα (b) {v[0]:.2f} s vs (a) {a:.2f} s: ' + ('(b) slower, yes' if v[0] > 1.5 * a else 'no')
    if g == 'fig10a':
        return 'see (b)'
    if g == 'fig11':
        ok = max(v[0:4]) < v[4] and max(v[6], v[7]) < v[5]
        return 'forces before Δθ̄: ' + ('yes' if ok else 'no')
    if g == 'fig13':
        held = v[2] > 0.1
        return ('α1 = α2 reached: ' + ('yes' if v[1] < 0.01 else 'no')) + ('' if held else ' (object dropped)')
    if g == 'fig14':
        held = v[4] > 0.1
        ok = max(v[0:3]) < 1e-4
        return ('at rest: ' + ('yes' if ok else 'no')) + ('' if held else ' (object dropped)')
    if g == 'fig15':
        held = v[2] > 0.1
        return (f'Δθ̄ < 0.01 at {v[0]:.1f} s (paper ≈ 25 s): ' + ('as slow' if 15 <= v[0] < 40 else 'no')) + ('' if held else ' (object dropped)')
groups = collections.OrderedDict()
for name in sorted(runs):
    groups.setdefault(name.split('-')[0], []).append(name)
for g, names in groups.items():
    cols = None
    print(f'\n### {g}\n')
    for name in names:
        head, body = runs[name]
        lines = [l.strip() for l in body.splitlines()]
        labels = [re.sub(r'^(HOLDS|FAILS) ', '', l).split(': ')[0] for l in lines]
        if cols is None and lines:
            cols = labels
            print('| variant | what changed | ' + ' | '.join(cols) + ' | verdict |')
            print('|---|---|' + '---|' * (len(cols) + 1))
        if lines:
            cells = [cell(l) for l in lines]
        else:
            cells = [re.sub(r'\(the simulation.*', '', head.replace('ERROR the run stopped', 'stopped'))] + [''] * (len(cols) - 1)
        print(f'| `{name}` | {what[name]} | ' + ' | '.join(cells) + f' | {verdict(name)} |')


"""Writes the experiment variants of scenarios/experiments/ (and the top-level claim files of the
non-reproductions they explain) from the paper-000 scenarios: each variant is its source's plant, law and
timing with one change, and probes in place of the source's checks. Run: python3 scenarios/experiments/generate.py
(it rewrites every experiment file); then the experiments' test (see README.md) and tables.py.
"""
import re, pathlib
root = pathlib.Path(__file__).resolve().parent.parent
out = root / 'experiments'

def settle(signal, band, minus=None, note=None, until=None):
    s = f'[[expect]]\nsignal = "{signal}"\n'
    if minus: s += f'minus = "{minus}"\n'
    s += f'band = {band}\nsettles_within_s = {until}\n'
    if note: s += f'note = "{note}"\n'
    return s

def maxabs(signal, frm, to, bound, minus=None, note=None):
    s = f'[[expect]]\nsignal = "{signal}"\n'
    if minus: s += f'minus = "{minus}"\n'
    s += f'from_s = {frm}\nto_s = {to}\nmax_abs = {bound}\n'
    if note: s += f'note = "{note}"\n'
    return s

def forces(T):
    return ''.join([
        settle('left.normal_force_n', 0.05, 'controller.f_d_left_n', 'settling time of Δf_left into 0.05 N', T),
        settle('right.normal_force_n', 0.05, 'controller.f_d_right_n', 'settling time of Δf_right into 0.05 N', T),
        settle('left.tangential_force_n', 0.05, 'controller.lambda_d_left_n', 'settling time of Δλ_left into 0.05 N', T),
        settle('right.tangential_force_n', 0.05, 'controller.lambda_d_right_n', 'settling time of Δλ_right into 0.05 N', T),
    ])

def alphas(T):
    return ''.join([
        settle('left.alpha_rad', 0.01, None, 'settling time of α_left into 0.01 rad', T),
        settle('right.alpha_rad', 0.01, None, 'settling time of α_right into 0.01 rad', T),
    ])

def alpha_diff(T, band=0.01):
    return settle('left.alpha_rad', band, 'right.alpha_rad', f'settling time of α1 − α2 into {band} rad', T)

def lowest(signal, bound, note):
    return f'[[expect]]\nsignal = "{signal}"\nmin = {bound}\nnote = "{note}"\n'

def grasp_health(T):
    return (lowest('object.y_m', 0.1, 'lowest object height (m)')
        + lowest('left.normal_force_n', 0.5, 'smallest left normal force (N)')
        + lowest('right.normal_force_n', 0.5, 'smallest right normal force (N)')
        + lowest('left.link_clearance_m', 0.0, 'smallest left link clearance (m)')
        + lowest('right.link_clearance_m', 0.0, 'smallest right link clearance (m)'))

PROBES = {
    'fig06': lambda T: forces(T) + alpha_diff(T),
    'fig08': lambda T: forces(T) + alphas(T) + settle('controller.delta_theta_bar_rad', 0.01, None, 'settling time of Δθ̄ into 0.01 rad', T),
    'fig10a': lambda T: settle('controller.delta_alpha_rad', 0.01, None, 'settling time of Δα into 0.01 rad', T)
        + settle('controller.delta_theta_bar_rad', 0.005, None, 'settling time of Δθ̄ into 0.005 rad', T),
    'fig10b': lambda T: settle('controller.delta_alpha_rad', 0.01, None, 'settling time of Δα into 0.01 rad', T)
        + settle('controller.delta_theta_rad', 0.005, None, 'settling time of Δθ into 0.005 rad', T),
    'fig11': lambda T: forces(T) + settle('controller.delta_theta_bar_rad', 0.01, None, 'settling time of Δθ̄ into 0.01 rad', T)
        + settle('controller.delta_theta_bar_rad', 0.002, None, 'settling time of Δθ̄ into 0.002 rad (1% of its start)', T)
        + settle('left.normal_force_n', 0.0025, 'controller.f_d_left_n', 'settling time of Δf_left into 0.0025 N (0.1% of f_d)', T)
        + settle('left.tangential_force_n', 0.0025, 'controller.lambda_d_left_n', 'settling time of Δλ_left into 0.0025 N', T)
        + maxabs('controller.delta_theta_bar_rad', T - 1, T, 0.01, None, 'Δθ̄ at the end'),
    'fig13': lambda T: alpha_diff(T) + maxabs('left.alpha_rad', T - 2, T, 0.01, 'right.alpha_rad', 'α1 − α2 over the last 2 s') + grasp_health(T),
    'fig14': lambda T: maxabs('object.vx_m_per_s', T - 5, T, 1e-4, None, 'object at rest (last 5 s): v_x')
        + maxabs('object.vy_m_per_s', T - 5, T, 1e-4, None, 'v_y')
        + maxabs('object.omega_rad_per_s', T - 5, T, 1e-4, None, 'ω')
        + alpha_diff(T) + grasp_health(T),
    'fig15': lambda T: settle('controller.delta_theta_bar_rad', 0.01, None, 'settling time of Δθ̄ into 0.01 rad (paper: ≈ 25 s)', T)
        + settle('controller.delta_theta_bar_rad', 0.003, None, 'settling time of Δθ̄ into 0.003 rad', T) + grasp_health(T),
}

NUMERICS = '''integrator = "trbdf2"
relative_tolerance = 1e-3
absolute_tolerance = 1e-4
stabilization = "baumgarte"
baumgarte_alpha_per_s = 20.0
baumgarte_beta_per_s = 20.0
'''

def variant(src, probe, name, what, *, numerics=False, right_base=None, grasp=None, signs=None):
    text = (root / src).read_text()
    head = text[: text.index('[[expect]]')]
    head = re.sub(r'^description = ".*"', f'description = "Experiment {name}: {what}"', head, count=1, flags=re.M)
    head = re.sub(r'^notes = """.*?"""', f'notes = """\nVariant of scenarios/{src} (see scenarios/experiments/README.md): {what}.\nThe expectations are probes: they measure settling times and end values, not claims.\n"""', head, count=1, flags=re.M | re.S)
    if numerics:
        head = re.sub(r'^integrator = "rk4"\n(substeps = \d+\n)?', NUMERICS, head, count=1, flags=re.M)
        assert 'trbdf2' in head, src
    if right_base is not None:
        bases = list(re.finditer(r'^base_m = \[[^\]]*\]', head, flags=re.M))
        m = bases[1]
        head = head[: m.start()] + f'base_m = [{right_base}, 0.0]' + head[m.end():]
    if signs is not None:
        head = re.sub(r'^(law = "paper000_gravity"\n)', rf'\1gravity_signs = "{signs}"\n', head, count=1, flags=re.M)
        assert 'gravity_signs' in head, src
    if grasp is not None:
        if re.search(r'^grasp_target = ', head, flags=re.M):
            head = re.sub(r'^grasp_target = ".*"', f'grasp_target = "{grasp}"', head, flags=re.M)
        else:
            head = re.sub(r'^(law = ".*"\n)', rf'\1grasp_target = "{grasp}"\n', head, count=1, flags=re.M)
    T = float(re.search(r'^duration_s = ([0-9.]+)', head, flags=re.M).group(1))
    (out / f'{name}.toml').write_text(head + PROBES[probe](T))

def rolling_and_numerics(stem, probe, fig):
    variant(f'{stem}.toml', probe, f'{fig}-exact', 'exact rolling, RK4 (as shipped)')
    variant(f'{stem}-paper-rolling.toml', probe, f'{fig}-paper', 'paper rolling, RK4 (as shipped)')
    variant(f'{stem}.toml', probe, f'{fig}-exact-ode23tb', "exact rolling, the paper's numerics (TR-BDF2 at atol 1e-4, rtol 1e-3, Baumgarte 20/20)", numerics=True)
    variant(f'{stem}-paper-rolling.toml', probe, f'{fig}-paper-ode23tb', "paper rolling, the paper's numerics (TR-BDF2 at atol 1e-4, rtol 1e-3, Baumgarte 20/20)", numerics=True)

for p in out.glob('*.toml'):
    p.unlink()
rolling_and_numerics('paper000-fig06-07-optimal-grasping', 'fig06', 'fig06')
rolling_and_numerics('paper000-fig08-09-orientation', 'fig08', 'fig08')
for ab, stem in [('a', 'paper000-fig10a-without-angle'), ('b', 'paper000-fig10b-with-angle')]:
    rolling_and_numerics(stem, f'fig10{ab}', f'fig10{ab}')
    for x in ['0.15', '0.1523']:
        variant(f'{stem}-paper-rolling.toml', f'fig10{ab}', f'fig10{ab}-paper-base{x}', f'paper rolling, RK4, right finger base x = {x} m (shipped 0.15481137)', right_base=x)
        variant(f'{stem}.toml', f'fig10{ab}', f'fig10{ab}-exact-base{x}', f'exact rolling, RK4, right finger base x = {x} m (shipped 0.15481137)', right_base=x)
for x in ['0.15', '0.155']:
    variant('paper000-fig08-09-orientation.toml', 'fig08', f'fig08-exact-base{x}', f'exact rolling, RK4, right finger base x = {x} m (shipped 0.1523)', right_base=x)
    variant('paper000-fig08-09-orientation-paper-rolling.toml', 'fig08', f'fig08-paper-base{x}', f'paper rolling, RK4, right finger base x = {x} m (shipped 0.1523)', right_base=x)
stem = 'paper000-fig11-12-theta-minus-0.2'
rolling_and_numerics(stem, 'fig11', 'fig11')
variant(f'{stem}.toml', 'fig11', 'fig11-exact-printed', 'exact rolling, RK4, grasp_target printed', grasp='printed')
variant(f'{stem}-paper-rolling.toml', 'fig11', 'fig11-paper-printed', 'paper rolling, RK4, grasp_target printed', grasp='printed')
variant(f'{stem}.toml', 'fig11', 'fig11-exact-printed-ode23tb', "exact rolling, grasp_target printed, the paper's numerics", grasp='printed', numerics=True)
rolling_and_numerics('paper000-fig13-gravity', 'fig13', 'fig13')
rolling_and_numerics('paper000-fig14-gravity', 'fig14', 'fig14')
rolling_and_numerics('paper000-fig15-dynamixel', 'fig15', 'fig15')
for fig, stem in [('fig13', 'paper000-fig13-gravity'), ('fig14', 'paper000-fig14-gravity'), ('fig15', 'paper000-fig15-dynamixel')]:
    variant(f'{stem}.toml', fig, f'{fig}-exact-printed-signs', 'exact rolling, RK4, the printed gravity signs of (28)-(29)', signs='printed')
    variant(f'{stem}-paper-rolling.toml', fig, f'{fig}-paper-printed-signs', 'paper rolling, RK4, the printed gravity signs of (28)-(29)', signs='printed')
    variant(f'{stem}.toml', fig, f'{fig}-exact-printed-signs-ode23tb', "exact rolling, the printed gravity signs, the paper's numerics", signs='printed', numerics=True)
print(len(list(out.glob('*.toml'))))

# Non-reproductions that a named condition explains: top-level claim files under that condition.
def claim_file(src, name, description, notes, entries):
    text = (root / src).read_text()
    head = text[: text.index('[[expect]]')]
    head = re.sub(r'^description = ".*"', f'description = "{description}"', head, count=1, flags=re.M)
    head = re.sub(r'^notes = """.*?"""', f'notes = """\n{notes}\n"""', head, count=1, flags=re.M | re.S)
    (root / f'{name}.toml').write_text(head + entries)

def claim(signal, source, text, *, minus=None, band, frm=None, to=None, within=None, outside_until=None, note=None):
    s = f'[[expect]]\nsignal = "{signal}"\n'
    if minus: s += f'minus = "{minus}"\n'
    if frm is not None: s += f'from_s = {frm}\n'
    if to is not None: s += f'to_s = {to}\n'
    s += f'band = {band}\n'
    if within is not None: s += f'settles_within_s = {within}\n'
    if outside_until is not None: s += f'outside_until_s = {outside_until}\n'
    s += f'claim = "{text}"\nsource = "{source}"\n'
    if note: s += f'note = "{note}"\n'
    return s + '\n'

# Figs. 6 and 13: their claims are in paper000-fig06-07-optimal-grasping.toml (exact rolling) and
# paper000-fig13-gravity-paper-rolling.toml, REPRODUCED there; no copy of those plants is needed.

FIG10B = "Using [43], unlike the proposed approach, the convergence of internal angles is slower such that the convergence of Δθ is slow, too"
FIG10A = "convergence to zero of the internal angles is reached in few seconds, and thus the convergence of Δθ is reached rapidly"
entries = claim('controller.delta_alpha_rad', 'paper 000 §4.2.4, Fig. 10(a)', FIG10A, band=0.01, within=1.5,
                note='(a): Δα settles into 0.01 rad within 1.5 s (measured 0.97 s) ...')
entries += claim('controller.delta_theta_bar_rad', 'paper 000 §4.2.4, Fig. 10(a)', FIG10A, band=0.005, within=1.0,
                 note='... and Δθ̄ into 0.005 rad within 1 s (0.59 s).')
claim_file('paper000-fig10a-without-angle-paper-rolling.toml', 'paper000-fig10a-internal-angles-fast-paper-rolling-equal-depth-base',
    'Paper 000 Fig. 10(a) under paper rolling with the equal-depth right base: the internal angles converge fast (claims)',
    'With paper rolling the Δα ordering of Fig. 10 ((b) slower than (a)) depends on the unprinted right-finger base:\n'
    'it holds for x = 0.15481137 (both soft contacts equally deep, this file: (a) 0.97 s, (b) 3.80 s) and x = 0.1523\n'
    '((a) 1.63 s, (b) 3.06 s), and reverses for the mirror-symmetric x = 0.15 ((a) 3.29 s, (b) 1.90 s). With exact\n'
    'rolling (a) and (b) converge together (4.26 s vs 4.38 s) for all three bases; the paper\'s numerics change\n'
    'nothing (scenarios/experiments/README.md, Fig. 10). Fig. 10 reflects paper rolling with an equal-depth base.\n'
    'Same plant, law and timing as paper000-fig10a-without-angle-paper-rolling.toml; twin: ...fig10b-...',
    entries)
entries = claim('controller.delta_alpha_rad', 'paper 000 §4.2.4, Fig. 10(b)', FIG10B, band=0.01, frm=1.0, outside_until=3.0,
                note='(b): from 1 s (where (a) has settled, at 0.97 s) Δα stays outside 0.01 rad until 3 s (it settles at 3.80 s).')
claim_file('paper000-fig10b-with-angle-paper-rolling.toml', 'paper000-fig10b-internal-angles-slower-paper-rolling-equal-depth-base',
    'Paper 000 Fig. 10(b) under paper rolling with the equal-depth right base: with the measured angle the internal angles converge more slowly (claims)',
    'Twin of paper000-fig10a-internal-angles-fast-paper-rolling-equal-depth-base (see its notes): the same plant\n'
    'under the comparison law with the measured angle. Same plant, law and timing as\n'
    'paper000-fig10b-with-angle-paper-rolling.toml; only the claims are encoded here.',
    entries)

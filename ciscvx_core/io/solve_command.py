"""``python -m ciscvx_core solve --task TASK.yaml --out DIR``: solve a task file, write outputs."""
import sys

ITERATION_HEADER = ('  iter      delta        J_px        J_ep   violation        cost   lin ms  '
                    'can ms  sol ms  oth ms  worst row')


def format_iteration(rec):
    """One line per SCP iteration: iteration, δ, J_px, J_ep, the nonlinear rows' violation at
    the linearization point, cost, ms per phase and the most violated row."""
    ph = rec.phase_ms
    return (f'{rec.iteration:6d} {rec.delta:10.3e} {rec.J_px:11.4e} {rec.J_ep:11.4e} '
            f'{rec.violation:11.4e} {rec.cost:11.4e} {ph.get("linearize", 0):8.1f}'
            f'{ph.get("canonicalize", 0):8.1f}{ph.get("solve", 0):8.1f}'
            f'{ph.get("other", 0):8.1f}  {rec.worst_row}')


PHASE_TITLES = {'descent': 'δ descent (δ > δ_min)', 'tail': 'δ_min tail (δ at δ_min)',
                'refine': 'mode-fixed refinement (fixed δ)'}


class PhaseTracker:
    """Reads the phase of each record as it arrives (``scp.profile.phases`` on the records so
    far) and says when a new one begins."""

    def __init__(self, delta_min):
        self.delta_min = delta_min
        self.records = []

    def boundary(self, rec):
        """The line to print before ``rec`` when it opens a phase, else None."""
        from ..scp.profile import phases
        self.records = self.records[-1:] + [rec]       # the rule needs one record back
        labels = phases(self.records, self.delta_min)
        if len(self.records) > 1 and labels[-1] == labels[0]:
            return None
        return f'-- {PHASE_TITLES.get(labels[-1], labels[-1])} from iteration {rec.iteration}'


def add_arguments(p):
    p.add_argument('--task', required=True, help='task YAML file (see config/*.yaml)')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                   help='override a solver setting, e.g. --set nodes=11 (repeatable)')
    p.add_argument('--no-figures', action='store_true', help='skip the HTML figures')
    p.add_argument('--quiet', action='store_true', help='no per-iteration lines')
    p.add_argument('--warm-start', default='', metavar='DIR',
                   help="start from an earlier plan: DIR's solution.npz (an earlier solve's "
                   'output folder), or, when DIR is a plan library (index.json of batch), its '
                   'valid plan nearest to the task (ciscvx_core.warm_start)')


def parse_overrides(items):
    out = {}
    for item in items:
        name, sep, value = item.partition('=')
        if not sep:
            raise ValueError(f'--set expects NAME=VALUE, got {item!r}')
        out[name.strip()] = value.strip()
    return out


def run(args):
    from ..pipeline import robot_model, solve
    from ..transcription.task import TaskError, check_discretization
    from .outputs import write_outputs
    from .tasks import load_task_file
    try:
        task, settings, model = load_task_file(args.task, robot_model)
        settings = settings.replace(**parse_overrides(args.set))
        check_discretization(model, task, settings)     # with the --set values too
        warm = None
        if getattr(args, 'warm_start', ''):
            from ..warm_start import warm_start_from_dir
            warm = warm_start_from_dir(args.warm_start, task, settings.nodes)
    except (TaskError, ValueError) as exc:
        print(f'solve: {exc}', file=sys.stderr)
        return 2
    print(f'solve: {model.name} on {task.terrain.kind} terrain, N = {settings.nodes}, '
          f'{settings.substeps} substeps, horizon [{task.t_min}, {task.t_max}] s')
    if warm is not None:
        print(f'solve: warm start from {warm.source} (distance {warm.distance:.4g})')
    if not args.quiet:
        print(ITERATION_HEADER)
    tracker = PhaseTracker(settings.delta_min)

    def callback(rec):
        if args.quiet:
            return
        line = tracker.boundary(rec)
        if line:
            print(line)
        print(format_iteration(rec), flush=True)

    result = solve(task, settings, model=model, callback=callback, warm_start=warm)
    if warm is not None and result.warm_start != warm.source:
        print(f'solve: the plan of {warm.source} has another node count: started naive')
    paths = write_outputs(result, args.out, figures=not args.no_figures)
    v = result.verification
    print(f'status: {result.status} ({result.message})')
    print(f'iterations {result.iterations}, solve {result.solve_time_s:.2f} s, compile '
          f'{result.compile_time_s:.2f} s, final time {result.final_time_s:.3f} s, '
          f'torque cost {result.torque_cost:.4g} N²m²s')
    ref = result.refinement
    if ref is not None:
        print(f'mode-fixed refinement: {ref.status} after {ref.iterations} iterations'
              f'{"" if ref.used else " (not used)"}; modes per contact (F flight, S stick, '
              f'L slide): {", ".join(ref.modes)}')
    if result.profile is not None:
        print('profile (SCP iterations and their seconds per phase):')
        print('\n'.join(result.profile.lines()))
    print(f'verification: {v.report}')
    print('wrote: ' + ', '.join(paths))
    return 0 if result.valid else 1

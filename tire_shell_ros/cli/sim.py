"""``tire-shell sim``: a MuJoCo vehicle on four tire nodes, in lockstep on /clock."""

import json
import sys

from tire_shell_ros.cli.errors import CliError


def add_arguments(parser):
    """Add the verb's options (the names and defaults of ``sim.options.SPECS``)."""
    from tire_shell_ros.sim.options import COUPLINGS, LOSS_LAWS, SCENARIOS, SimOptions
    defaults = SimOptions()
    parser.add_argument('--scenario', choices=SCENARIOS, default=defaults.scenario,
                        help='settle: from rest; coastdown: from --speed-kmh on a flat road, '
                             'only the tires slow it; drive: a road profile at speed '
                             '(default %(default)s)')
    parser.add_argument('--duration', type=float, default=defaults.duration, metavar='S',
                        help='simulated time [s] (default %(default)s)')
    parser.add_argument('--coupling', choices=COUPLINGS, default=defaults.coupling,
                        help='force: the tires carry the car (deflection in); estimate: '
                             "MuJoCo's contact carries it (wheel_load in), the tires' drag "
                             'acts (default %(default)s)')
    parser.add_argument('--vehicle', default=defaults.vehicle, metavar='NAME|PATH',
                        help='vehicle file (default %(default)s)')
    parser.add_argument('--rate', type=float, default=defaults.step_rate, metavar='HZ',
                        dest='step_rate', help='simulation steps per second (default '
                                               '%(default)s)')
    parser.add_argument('--speed-kmh', type=float, default=None, metavar='KMH',
                        help="start speed (default: the scenario's: settle 0, coastdown 120, "
                             'drive 80)')
    parser.add_argument('--wrench-timeout', type=float, default=defaults.wrench_timeout,
                        metavar='S', help='wall time a step waits for the wheels; a later '
                                          'wheel is missed, its last wrench held (default '
                                          '%(default)s)')
    parser.add_argument('--startup-timeout', type=float, default=defaults.startup_timeout,
                        metavar='S', help='wall time for the wheels and the recorder to start '
                                          '(default %(default)s)')
    parser.add_argument('--record', default='', metavar='DIR',
                        help='record every topic into this new bag folder')
    parser.add_argument('--loss', choices=LOSS_LAWS, default=defaults.loss_law,
                        dest='loss_law', help='loss law of the wheels (default %(default)s)')
    parser.add_argument('--params-file', default='', metavar='FILE',
                        help="the wheels' parameters (default: the installed params.yaml)")
    parser.add_argument('--no-wheels', action='store_false', dest='start_wheels',
                        help='do not start the wheels: use ones already running (use_sim_time, '
                             'wheel_speed_source joint_state on /joint_states)')
    parser.add_argument('--no-respawn', action='store_false', dest='respawn',
                        help='a wheels process that exits is not started again')
    parser.add_argument('--audit', action='store_true', dest='audit_inputs',
                        help='check each wrench against the table at its own step inputs '
                             '(coupling force); count lagged answers')
    parser.add_argument('--trace', default='', metavar='CSV', help='write every step here')
    parser.add_argument('--json', action='store_true',
                        help='print the summary as JSON (progress goes to stderr)')


def run(args):
    """Check the options, run the simulation, print the summary."""
    from tire_shell_ros.sim.options import check, SimOptions
    from tire_shell_ros.sim.run import run_process
    try:
        options = check(SimOptions(
            scenario=args.scenario, duration=args.duration, coupling=args.coupling,
            vehicle=args.vehicle, step_rate=args.step_rate,
            speed_kmh=-1.0 if args.speed_kmh is None else args.speed_kmh,
            wrench_timeout=args.wrench_timeout, startup_timeout=args.startup_timeout,
            record=args.record, loss_law=args.loss_law, params_file=args.params_file,
            start_wheels=args.start_wheels, respawn=args.respawn,
            audit_inputs=args.audit_inputs, trace=args.trace))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    out = sys.stderr if args.json else sys.stdout

    def report(summary):
        if args.json:
            print(json.dumps(summary, indent=2), flush=True)

    return run_process(options, label='tire-shell sim: error', report=report,
                       say=lambda line: print(line, file=out, flush=True),
                       args=['tire-shell'])

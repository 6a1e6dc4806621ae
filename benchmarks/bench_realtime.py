"""Realtime runs of the paper's case 1 through both nodes over DDS, many times, side by side.

For each of ``--runs`` realtime runs (plant on the wall clock, controller answering the
newest state, the recorder recording every step; optionally a ``~/errors`` subscriber
printing every message, as a user's ``ros2 topic echo`` would) this prints: contact kept
(no period off the surface after the first contact, by the plant's own count over every
period, and true f_n < 0 in every recorded row),
rms e_f against the lockstep run of the same case at the same instants (the ROS-free runner, equal to lockstep
step for step), max |e_p|, the state-to-applied-command delay in periods (median, p99 and
max, from the plant's ground truth), late ticks and overruns of the plant's period,
stale periods, scheduled commands that came after their boundary (miss; NaN with a
stamped plant), states the controller dropped, supervisor trips (and the first trip's reason
from the controller's log), the CPU share of a core
of each node and the share of the plant's periods the recording kept (rec %: a starved
recorder loses rows; the verdicts then rest on the rows it kept and the plant's count),
the CPU time the hypervisor took from this virtual machine during the run (steal ms, both
CPUs; a host stall the nodes cannot see coming), beside a bare rclpy round trip between two
processes measured in the same run. Then the distribution over the runs. No asserts: the
machines are shared and noisy.

``--fault`` injects one fault into every run, FAULT_AT seconds into it: ``plant_stop`` (the
plant process stopped for 0.5 s), ``wrench_gap`` (no wrench for 0.2 s), ``stiffness_jump``
(the surface becomes 4x stiffer, unannounced), ``starve`` (the controller gets the CPU only
2 ms in every 10 ms for 1 s), ``host_stall`` (both nodes stopped together for 75 ms, five times
0.5 s apart, as a hypervisor's stall takes the whole machine: the plant then loses the
periods, and the controller wakes to states that are old on the wall clock),
``controller_stall`` (the same stalls of the controller alone, the plant running on),
``stuck_reader`` (a process that subscribes to every per-period topic of the loop, reliable
and STUCK_DEPTH deep as a recorder would, and never takes a message: a hung viewer or a
paused echo; from FAULT_AT to the end). A
run then counts as safe when it held or the supervisor tripped, and no command exceeded the
effort limits.

    .venv/bin/python benchmarks/bench_realtime.py --runs 20 --duration 20 [--echo] [--rate 1000]
    .venv/bin/python benchmarks/bench_realtime.py --runs 3 --duration 6 --fault plant_stop
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vsa_tools.fast_run import load_params, run_scenario  # noqa: E402
from vsa_tools.launch import Launch  # noqa: E402
from vsa_tools.recording import Recording  # noqa: E402

CLK_TCK = os.sysconf('SC_CLK_TCK')
STARTUP = 0.05
"""[s] of sim time excluded from the contact check (the first samples of the approach)."""
FAULTS = ('none', 'plant_stop', 'wrench_gap', 'stiffness_jump', 'starve', 'host_stall', 'controller_stall',
          'stuck_reader')
STUCK_DEPTH = 2000
"""The stuck reader's reliable history (the depth of the loop's own writers)."""
STUCK_TOPICS = ('joint_states', 'vsa_plant_sim/ground_truth', 'ft_sensor/wrench', 'effort_controller/commands_stamped',
                'vsa_controller/errors', 'vsa_controller/state')
"""The per-period topics of the loop the stuck reader subscribes to."""
FAULT_AT = 2.0
"""[s] into the run (sim time for the plant's own faults, wall time after the loop started
for the process faults: realtime keeps the two together)."""
HOST_STALL, HOST_STALLS = 0.075, 5
"""host_stall, controller_stall: [s] each stall lasts (30 periods at 400 Hz, the longest seen in this machine's
sittings), and how many."""
EFFORT_LIMITS = np.array([100.0, 60.0])
"""[N m] the URDF's."""


def cpu_seconds(pid: int) -> float | None:
    """utime + stime [s] of a process (None once it is gone)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def thread_cpu(pid: int) -> dict[int, tuple[str, float, int]]:
    """{thread id: (name, utime + stime [s], the CPU it last ran on)} of a process's threads
    ({} once it is gone): a node whose CPU share is high can be told apart (its main thread
    working slowly, or another thread of it busy)."""
    out = {}
    try:
        tids = [int(t) for t in os.listdir(f'/proc/{pid}/task')]
    except (FileNotFoundError, ProcessLookupError):
        return out
    for tid in tids:
        try:
            text = Path(f'/proc/{pid}/task/{tid}/stat').read_text()
        except (FileNotFoundError, ProcessLookupError):
            continue
        name = text[text.index('(') + 1:text.rindex(')')]
        fields = text.rsplit(')', 1)[1].split()
        out[tid] = (name, (int(fields[11]) + int(fields[12])) / CLK_TCK, int(fields[36]))
    return out


def busiest_threads(first: dict, last: dict, seconds: float, top: int = 3) -> str:
    """The ``top`` threads by CPU share between two thread_cpu readings, in words."""
    shares = sorted(((v[1] - first.get(tid, (v[0], 0.0, 0))[1]) / max(1e-9, seconds), tid, v[0], v[2])
                    for tid, v in last.items())[::-1][:top]
    return ', '.join(f'{name} ({tid}) {100 * share:.0f} % on cpu {cpu}' for share, tid, name, cpu in shares)


def steal_seconds() -> float:
    """CPU time the hypervisor took from this (virtual) machine since boot, summed over its
    CPUs [s] (/proc/stat 'steal'; NaN where the kernel does not report it): a run whose
    loop lost periods while the guest had little else to do usually shows it here."""
    try:
        fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
        return int(fields[8]) / CLK_TCK
    except (OSError, IndexError, ValueError):
        return float('nan')


def held_run(r: dict) -> bool:
    """A run that held: contact kept, rms e_f <= 1.5x the lockstep reference's (at the same
    times, ``matched_rms``), max |e_p| <= 1 mm."""
    return bool(r['contact'] and r['rms_e_f'] <= 1.5 * r['ref_rms'] and r['max_e_p'] <= 1e-3)


def matched_rms(ref, rec) -> float:
    """rms e_f [N] of the lockstep reference ``ref`` at the times of the rows the run's
    recording ``rec`` kept. A recorder that falls behind keeps the start (the contact
    transient, the largest errors) and loses rows later, so the recording's rms over its own
    rows is weighted towards the start; the reference over the same instants is the fair
    comparison (seen at 1 kHz on a slow host: 23-44 % of the rows kept, the whole-run
    ratio 1.36-1.78x for runs whose error after the first second was below the reference's)."""
    t_ref = np.asarray(ref['t'], dtype=float)
    e_ref = np.asarray(ref['e_f'], dtype=float).reshape(len(t_ref), -1)
    t = np.asarray(rec['t'], dtype=float)
    kept = np.all(np.isfinite(np.asarray(rec['e_f'], dtype=float).reshape(len(t), -1)), axis=1)
    if len(t_ref) < 2 or not kept.any():
        return float(np.sqrt(np.mean(e_ref ** 2)))
    T = t_ref[1] - t_ref[0]
    idx = np.clip(np.rint((t[kept] - t_ref[0]) / T).astype(int), 0, len(t_ref) - 1)
    return float(np.sqrt(np.mean(e_ref[idx] ** 2)))


# --- child modes -----------------------------------------------------------------------
def serve_echo(count: int) -> None:
    """Round-trip partner: republish every 'vsa_bench/ping' on 'vsa_bench/pong'."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    rclpy.init()
    node = rclpy.create_node('vsa_bench_echo')
    pub = node.create_publisher(Float64MultiArray, 'vsa_bench/pong', 10)
    seen = [0]

    def back(msg):
        pub.publish(msg)
        seen[0] += 1
    node.create_subscription(Float64MultiArray, 'vsa_bench/ping', back, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    end = time.monotonic() + 60.0
    while seen[0] < count and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


def stuck_reader() -> None:
    """Subscribe to STUCK_TOPICS (reliable, STUCK_DEPTH deep) and never take a message, until
    SIGTERM (the stuck_reader fault)."""
    import signal
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('vsa_bench_stuck_reader')
    qos = QoSProfile(depth=STUCK_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    for topic in STUCK_TOPICS:
        node.create_subscription(WrenchStamped if topic.endswith('wrench') else JointState, topic, lambda _m: None, qos)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    while not stop:
        time.sleep(0.1)             # (never spun: the messages stay in the readers' histories)
    node.destroy_node()
    rclpy.try_shutdown()


def print_errors(topic: str) -> None:
    """A user's `ros2 topic echo <topic>`: print every message until SIGINT."""
    import signal
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('vsa_bench_topic_echo')
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    node.create_subscription(JointState, topic, lambda m: print(m, flush=True), 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    while not stop:
        ex.spin_once(timeout_sec=0.1)
    node.destroy_node()
    rclpy.try_shutdown()


def round_trip(count: int = 400) -> np.ndarray:
    """Bare rclpy round trips [s] to a partner process (publish -> its callback -> back)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    partner = subprocess.Popen([sys.executable, __file__, '--serve-echo', str(count)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('vsa_bench_ping', context=ctx)
    got: list[float] = []
    node.create_subscription(Float64MultiArray, 'vsa_bench/pong', lambda m: got.append(time.perf_counter()), 10)
    pub = node.create_publisher(Float64MultiArray, 'vsa_bench/ping', 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        end = time.monotonic() + 30.0
        while (pub.get_subscription_count() == 0 or node.count_publishers('vsa_bench/pong') == 0) \
                and time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        out = []
        for _ in range(count):
            n = len(got)
            t0 = time.perf_counter()
            pub.publish(Float64MultiArray(data=[t0]))
            deadline = time.monotonic() + 1.0
            while len(got) == n and time.monotonic() < deadline:
                ex.spin_once(timeout_sec=0.01)
            if len(got) > n:
                out.append(got[-1] - t0)
            time.sleep(0.0025)
        return np.array(out)
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        try:            # (it ends after `count` echoes: one ping it never saw keeps it waiting)
            partner.wait(timeout=10)
        except subprocess.TimeoutExpired:
            partner.terminate()
            partner.wait(timeout=10)


# --- one run ---------------------------------------------------------------------------
def variant(params: Path, rate: int, fault: str, out: Path) -> Path:
    """The params file for the given control rate (400 Hz: as shipped; 1000 Hz: T = 1 ms,
    2 physics steps of 0.5 ms) and plant-side fault, written to ``out``."""
    if rate == 400 and fault not in ('wrench_gap', 'stiffness_jump'):
        return params
    doc = yaml.safe_load(params.read_text())
    plant = doc['vsa_plant_sim']['ros__parameters']
    if rate != 400:
        T = 1.0 / rate
        plant['control_period'] = T
        plant['physics_steps_per_control'] = max(1, round(T / 0.0005))
        doc['vsa_controller']['ros__parameters']['sample_time'] = T
    if fault == 'wrench_gap':
        plant['fault.wrench_gap'] = [FAULT_AT, 0.2]
    if fault == 'stiffness_jump':
        plant['fault.stiffness_jump'] = [FAULT_AT, 4.0 * float(plant['surface']['k_e'])]
    path = out / f'{params.stem}_{rate}hz_{fault}.yaml'
    path.write_text(yaml.safe_dump(doc))
    return path


def inject(fault: str, procs: dict, started: float) -> None:
    """The process faults, once FAULT_AT wall seconds after the loop started (call it often)."""
    if fault not in ('plant_stop', 'starve', 'host_stall', 'controller_stall', 'stuck_reader') \
            or time.monotonic() - started < FAULT_AT:
        return
    import signal
    if fault == 'stuck_reader':     # (stopped with the run: one_run terminates it)
        procs['stuck_reader'] = subprocess.Popen([sys.executable, __file__, '--stuck-reader'],
                                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return
    if fault in ('host_stall', 'controller_stall'):
        pids = [procs['vsa_controller'].pid] + ([procs['vsa_plant_sim'].pid] if fault == 'host_stall' else [])
        for i in range(HOST_STALLS):
            if i:
                time.sleep(0.5)
            for pid in pids:
                os.kill(pid, signal.SIGSTOP)
            time.sleep(HOST_STALL)
            for pid in pids:          # (the controller first: it wakes to the state it had)
                os.kill(pid, signal.SIGCONT)
        return
    if fault == 'plant_stop':
        pid = procs['vsa_plant_sim'].pid
        os.kill(pid, signal.SIGSTOP)
        time.sleep(0.5)
        os.kill(pid, signal.SIGCONT)
        return
    pid = procs['vsa_controller'].pid
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        os.kill(pid, signal.SIGSTOP)
        time.sleep(0.008)
        os.kill(pid, signal.SIGCONT)
        time.sleep(0.002)


def summary_value(log: str, key: str) -> float:
    m = re.findall(rf'(?<!\w){key} (\d+)', log)      # (not saturated_steps for steps)
    return float(m[-1]) if m else float('nan')


def one_run(params: Path, duration: float, out: Path, echo: bool, domain_id: int, fault: str = 'none') -> dict:
    rec_path = out / 'rec.npz'
    launch = Launch(params, 'realtime', duration, rec_path, domain_id=domain_id, output_dir=out,
                    ready_timeout=90.0, stop_timeout=20.0)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    echo_proc = None
    if echo:
        echo_proc = subprocess.Popen([sys.executable, __file__, '--print-errors', 'vsa_controller/errors'],
                                     stdout=open(out / 'echo.txt', 'w'), stderr=subprocess.STDOUT, env=env)
    launch.start()
    steal_first = steal_seconds()
    pids = {n: p.pid for n, p in launch.procs.items()}
    first = {n: cpu_seconds(pid) for n, pid in pids.items()}
    threads_first = {n: thread_cpu(pid) for n, pid in pids.items()}
    t_first = time.monotonic()
    last, t_last = dict(first), dict.fromkeys(pids, t_first)
    threads_last = dict(threads_first)
    plant = launch.procs['vsa_plant_sim']
    end = time.monotonic() + 10 * duration + 60
    pending = fault
    while plant.poll() is None and time.monotonic() < end:
        time.sleep(0.2)
        if pending != 'none' and time.monotonic() - t_first >= FAULT_AT:
            inject(pending, launch.procs, t_first)
            pending = 'none'
        for n, pid in pids.items():
            c = cpu_seconds(pid)
            if c is not None and launch.procs[n].poll() is None:
                last[n], t_last[n] = c, time.monotonic()
                threads_last[n] = thread_cpu(pid) or threads_last[n]
    steal = steal_seconds() - steal_first
    stuck = launch.procs.pop('stuck_reader', None)
    if stuck is not None:
        stuck.terminate()
        stuck.wait(timeout=10)
    codes = launch.stop()
    if echo_proc is not None:
        echo_proc.terminate()
        echo_proc.wait(timeout=10)
    cpu = {n: (last[n] - first[n]) / max(1e-9, t_last[n] - t_first) if first[n] is not None else float('nan')
           for n in pids}
    logs = {n: launch.log(n) for n in pids}
    threads = {n: busiest_threads(threads_first[n], threads_last[n], t_last[n] - t_first) for n in pids}
    (out / 'threads.txt').write_text(''.join(f'{n}: {v}\n' for n, v in threads.items()))
    row = dict(codes=codes, cpu=cpu, logs=logs, steal=steal, threads=threads)
    if not rec_path.exists():
        row['error'] = 'no recording'
        return row
    rec = Recording.load(rec_path)
    t = rec['t']
    truth_f_n = np.ravel(rec['truth_f_n'])
    after = (t >= STARTUP) & np.isfinite(truth_f_n)      # (rows whose ground truth the recorder kept)
    off_surface = summary_value(logs.get('vsa_plant_sim', ''), 'off_surface_periods')  # the plant's, every period
    row.update(rec=rec, steps=len(rec), contact=bool(np.all(truth_f_n[after] < 0)) and not off_surface > 0,
               off_surface=off_surface, recorded=float(np.mean(np.isfinite(truth_f_n))) * len(rec) / max(
                   1.0, summary_value(logs.get('vsa_plant_sim', ''), 'steps')),
               rms_e_f=float(np.sqrt(np.nanmean(rec['e_f'] ** 2))),
               max_e_p=float(np.nanmax(np.abs(rec['e_p']))))
    d = rec.series.get('truth_cmd_delay', np.full(len(rec), np.nan))
    d = d[np.isfinite(d)]
    row['delay'] = (float(np.median(d)), float(np.percentile(d, 99)), float(d.max())) if d.size else (np.nan,) * 3
    plant_log, ctrl_log = logs.get('vsa_plant_sim', ''), logs.get('vsa_controller', '')
    for key in ('late_ticks', 'overruns', 'stale_steps', 'steps', 'missed_schedules'):
        row[f'plant_{key}'] = summary_value(plant_log, key)
    row['dropped'] = summary_value(ctrl_log, 'dropped_states')
    row['trips'] = len(re.findall(r'SAFE MODE at', ctrl_log))
    m = re.search(r'SAFE MODE at (t = [\d.]+ s: [^;]*);', ctrl_log)
    row['trip_reason'] = m.group(1) if m else ''
    row['within_limits'] = bool(np.all(np.abs(rec['tau']) <= EFFORT_LIMITS))
    m = re.search(r'answer \(arrival to commands out\): median ([\d.]+) ms, p99 ([\d.]+) ms', ctrl_log)
    row['answer_ms'] = (float(m.group(1)), float(m.group(2))) if m else (np.nan, np.nan)
    return row


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--runs', type=int, default=5)
    ap.add_argument('--duration', type=float, default=10.0, help='sim seconds per run')
    ap.add_argument('--params', type=Path, default=ROOT / 'config' / 'realtime_case1.yaml')
    ap.add_argument('--rate', type=int, default=400, choices=(400, 1000), help='control rate [Hz]')
    ap.add_argument('--echo', action='store_true', help='a ~/errors subscriber printing every message beside each run')
    ap.add_argument('--markdown', action='store_true', help="also print the runs as a Markdown table (the README's)")
    ap.add_argument('--keep', type=Path, help='keep the runs (logs, recordings) here')
    ap.add_argument('--fault', choices=FAULTS, default='none', help='inject this fault into every run')
    ap.add_argument('--serve-echo', type=int, help=argparse.SUPPRESS)
    ap.add_argument('--print-errors', help=argparse.SUPPRESS)
    ap.add_argument('--stuck-reader', action='store_true', help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.serve_echo:
        serve_echo(a.serve_echo)
        return 0
    if a.print_errors:
        print_errors(a.print_errors)
        return 0
    if a.stuck_reader:
        stuck_reader()
        return 0
    base = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix='vsa_bench_rt_'))
    base.mkdir(parents=True, exist_ok=True)
    params = variant(a.params.resolve(), a.rate, a.fault, base)
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    rt = round_trip()
    print(f'bare rclpy round trip between two processes: median {1e3 * np.median(rt):.3f} ms, '
          f'p99 {1e3 * np.percentile(rt, 99):.3f} ms ({rt.size} trips)')
    ref_params = load_params(params, {'vsa_plant_sim': {'mode': 'lockstep'},
                                      'vsa_controller': {'mode': 'lockstep', 'loop_delay': 0}})
    t0 = time.perf_counter()
    ref = run_scenario(ref_params, a.duration, name='lockstep reference')
    ref_rms = float(np.sqrt(np.mean(ref['e_f'] ** 2)))
    print(f'lockstep reference (ROS-free, equal to lockstep step for step): rms e_f {ref_rms:.4f} N, '
          f'max |e_p| {1e3 * np.max(np.abs(ref["e_p"])):.3f} mm ({time.perf_counter() - t0:.1f} s)')
    print(f'{a.runs} realtime runs of {a.duration:g} s at {a.rate} Hz{" with a ~/errors echo" if a.echo else ""}, '
          f'recorder on; params {params.name}; fault: {a.fault}')
    head = (f'{"run":>3} {"contact":>7} {"rms e_f":>8} {"x lock":>6} {"max e_p":>8} {"delay med/p99/max":>17} '
            f'{"late":>5} {"ovr":>4} {"stale":>5} {"miss":>5} {"drop":>5} {"trip":>4} {"answer ms":>11} '
            f'{"cpu plant":>9} {"cpu ctrl":>8} {"cpu rec":>7} {"rec %":>5} {"steal ms":>8} exit')
    print(head)
    rows = []
    for i in range(a.runs):
        out = base / f'run{i:02d}'
        out.mkdir(exist_ok=True)
        r = one_run(params, a.duration, out, a.echo, domain, a.fault)
        r['ref_rms'] = matched_rms(ref, r['rec']) if 'rec' in r else ref_rms
        rows.append(r)
        if 'error' in r:
            print(f'{i:3d} {r["error"]}: exit codes {r["codes"]}, logs in {out}')
            continue
        cpu = r['cpu']
        print(f'{i:3d} {"yes" if r["contact"] else "NO":>7} {r["rms_e_f"]:8.4f} {r["rms_e_f"] / r["ref_rms"]:6.2f} '
              f'{1e3 * r["max_e_p"]:6.3f}mm {r["delay"][0]:5.1f}/{r["delay"][1]:4.1f}/{r["delay"][2]:4.1f}   '
              f'{r["plant_late_ticks"]:5.0f} {r["plant_overruns"]:4.0f} {r["plant_stale_steps"]:5.0f} '
              f'{r["plant_missed_schedules"]:5.0f} {r["dropped"]:5.0f} {r["trips"]:4d} '
              f'{r["answer_ms"][0]:5.3f}/{r["answer_ms"][1]:5.3f} '
              f'{100 * cpu.get("vsa_plant_sim", np.nan):8.0f}% {100 * cpu.get("vsa_controller", np.nan):7.0f}% '
              f'{100 * cpu.get("vsa_recorder", np.nan):6.0f}% {100 * r["recorded"]:5.0f} {1e3 * r["steal"]:8.0f} '
              f'{r["codes"]}', flush=True)
        if r['trip_reason']:
            print(f'    the first trip: {r["trip_reason"]}', flush=True)
        if not held_run(r) or max(cpu.get(n, 0.0) for n in ('vsa_plant_sim', 'vsa_controller')) > 0.8:
            for n in ('vsa_plant_sim', 'vsa_controller'):     # (which thread took the CPU)
                print(f'    busiest threads of {n}: {r["threads"].get(n, "")}', flush=True)
    ok = [r for r in rows if 'error' not in r]
    if ok:
        held = [r for r in ok if held_run(r)]
        rms = np.array([r['rms_e_f'] for r in ok])
        ratio = np.array([r['rms_e_f'] / r['ref_rms'] for r in ok])
        print(f'held (contact kept, rms e_f <= 1.5x lockstep at the same instants, max |e_p| <= 1 mm): '
              f'{len(held)} of {a.runs}; '
              f'contact kept in {sum(r["contact"] for r in ok)} of {a.runs}')
        safe = [r for r in ok if (r['contact'] or r['trips']) and r['within_limits']]
        print(f'safe (held or tripped the supervisor, every command within the limits): {len(safe)} of {a.runs}; '
              f'tripped in {sum(r["trips"] > 0 for r in ok)}')
        print(f'rms e_f over the runs: median {np.median(rms):.4f} N, max {rms.max():.4f} N; x lockstep at the '
              f'same instants: median {np.median(ratio):.2f}x, max {ratio.max():.2f}x')
        for n in ('vsa_plant_sim', 'vsa_controller', 'vsa_recorder'):
            c = np.array([r['cpu'].get(n, np.nan) for r in ok])
            print(f'cpu {n}: median {100 * np.nanmedian(c):.0f} % of a core, max {100 * np.nanmax(c):.0f} %')
    if a.markdown and ok:
        print(markdown(ok))
    print(f'runs kept in {base}' if a.keep else '')
    return 0


def markdown(rows: list[dict]) -> str:
    """The runs as the README's Markdown table."""
    out = ['| run | contact kept | rms e_f [N] | x lockstep | max \\|e_p\\| [mm] | delay median / p99 / max [periods] '
           '| late ticks | lost periods | stale periods | missed schedules | dropped states | trips '
           '| answer median / p99 [ms] | CPU plant / controller / recorder [% of a core] | rows recorded [%] '
           '| host steal [ms] |',
           '|' + '---|' * 16]
    for i, r in enumerate(rows):
        cpu = [100 * r['cpu'].get(n, np.nan) for n in ('vsa_plant_sim', 'vsa_controller', 'vsa_recorder')]
        x_lock = r['rms_e_f'] / r['ref_rms']
        out.append(f'| {i} | {"yes" if r["contact"] else "NO"} | {r["rms_e_f"]:.4f} | {x_lock:.2f} '
                   f'| {1e3 * r["max_e_p"]:.3f} | {r["delay"][0]:.1f} / {r["delay"][1]:.1f} / {r["delay"][2]:.1f} '
                   f'| {r["plant_late_ticks"]:.0f} | {r["plant_overruns"]:.0f} | {r["plant_stale_steps"]:.0f} '
                   f'| {r["plant_missed_schedules"]:.0f} | {r["dropped"]:.0f} | {r["trips"]} '
                   f'| {r["answer_ms"][0]:.3f} / {r["answer_ms"][1]:.3f} '
                   f'| {cpu[0]:.0f} / {cpu[1]:.0f} / {cpu[2]:.0f} | {100 * r["recorded"]:.0f} '
                   f'| {1e3 * r["steal"]:.0f} |')
    return '\n'.join(out)


if __name__ == '__main__':
    sys.exit(main())

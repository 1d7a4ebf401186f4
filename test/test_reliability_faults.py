"""
Faults around a running ``tire_shell_node`` (issue 8): child processes, real DDS on loopback.

- Its inputs' publisher dies and another comes back: the 10 Hz check turns the silence into a
  "stale" ERROR with no input arriving, the outputs stop, and resume with an OK status.
- A publisher floods it as fast as Python can publish while a stalled subscriber sits on its
  outputs, recording on: the node's RSS (psutil) stays bounded, it still answers afterwards,
  and its bag holds exactly the messages its /diagnostics counters say it received.
- The recording disk fills up (a real tmpfs when this runs as root): outputs continue, the
  status says the recording failed, the bag is readable and ``bag repair`` finishes it once
  space is free.
- SIGINT and SIGTERM at seeded random moments while it records at 500 Hz: exit code 0, the bag
  finished (metadata.yaml), the mcap reader's CRC checks pass, and every count agrees.

test_node.py / test_node_modes.py cover the single-input cases (stale deflection with speed
still arriving, NaN, a 6 kB file-size limit); nothing here repeats them.
"""

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from mcap.reader import make_reader
import psutil
import pytest
from std_msgs.msg import Float64
import yaml

from node_harness import diagnostic_statuses, Peer, ros_env, start_node, status_level, temp_dir
from tire_shell_ros.bag import BagReader

# One process feeding wheels: paced (--rate) or flat out (--rate 0); optionally a subscriber
# on each wheel's outputs that is never spun (a stalled consumer). Prints what it sent.
FEEDER = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64
    namespaces, rate, duration, stall = sys.argv[1].split(','), float(sys.argv[2]), \\
        float(sys.argv[3]), sys.argv[4] == 'stall'
    rclpy.init()
    node = rclpy.create_node('reliability_feeder')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [(node.create_publisher(Float64, ns + '/deflection', qos),
             node.create_publisher(Float64, ns + '/wheel_speed', qos)) for ns in namespaces]
    if stall:
        stalled = [node.create_subscription(WrenchStamped, ns + '/tire_wrench', lambda m: None,
                                            10) for ns in namespaces]
    deadline = time.monotonic() + 30
    while (any(p.get_subscription_count() == 0 for pair in pubs for p in pair)
           and time.monotonic() < deadline):
        time.sleep(0.02)
    print('matched', flush=True)
    deflection, speed = Float64(data=0.02), Float64()
    sent = 0
    start = time.monotonic()
    end = start + duration
    while time.monotonic() < end:
        for d_pub, s_pub in pubs:
            d_pub.publish(deflection)
            speed.data = 20.0 + (sent % 1000) * 0.01
            s_pub.publish(speed)
        sent += 1
        if rate > 0:
            delay = start + sent / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    print(json.dumps({'sent_per_wheel': sent, 'seconds': time.monotonic() - start}),
          flush=True)
    time.sleep(0.5)  # let reliable samples drain before the writers go away
""")


def start_feeder(namespaces, rate_hz, duration_s, stall=False):
    return subprocess.Popen(
        [sys.executable, '-c', FEEDER, ','.join(namespaces), str(rate_hz), str(duration_s),
         'stall' if stall else 'no'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=ros_env())


def feeder_report(feeder, timeout=120):
    out, _ = feeder.communicate(timeout=timeout)
    for line in out.splitlines():
        if line.startswith('{'):
            return json.loads(line)
    raise AssertionError(f'feeder printed no report:\n{out}')


def latest_status(peer, node_name):
    statuses = diagnostic_statuses(peer.received.get('/diagnostics', []), node_name)
    return statuses[-1] if statuses else None


def latest_level_is(peer, node_name, level):
    """Tell whether the node's latest status is at ``level`` (False before its first one)."""
    status = latest_status(peer, node_name)
    return status is not None and status_level(status) == level


def key_values(status):
    return {kv.key: kv.value for kv in status.values}


def check_finished_bag(bag):
    """Assert a bag is finished and whole; return its message counts per topic."""
    assert (bag / 'metadata.yaml').is_file(), sorted(p.name for p in bag.iterdir())
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    with BagReader(bag) as reader:
        assert reader.unfinished == [], reader.problems()
        counts = {name: info.message_count for name, info in reader.topics.items()}
        scanned = sum(1 for _ in reader.messages())
    indexed = 0
    for name in meta['relative_file_paths']:
        with open(bag / name, 'rb') as stream:
            mcap = make_reader(stream, validate_crcs=True)
            indexed += sum(1 for _ in mcap.iter_messages())
            assert mcap.get_summary() is not None
    assert scanned == indexed == meta['message_count'] == sum(counts.values())
    return counts


@pytest.fixture(scope='module')
def log_dir():
    return temp_dir('tire_shell_reliability_')


def test_inputs_vanish_and_come_back(log_dir):
    ns, name = '/vb', '/vb/tire_shell_node'
    node = start_node(log_dir, namespace=ns, params={'stale_timeout': 0.5})
    peer = Peer('reliability_vanish_peer')
    wrenches = peer.collect(WrenchStamped, f'{ns}/tire_wrench')
    peer.collect(DiagnosticArray, '/diagnostics')
    feeder = None
    try:
        feeder = start_feeder([ns], 100, 60)
        assert peer.spin_until(lambda: len(wrenches) >= 50, 60.0), node.output()
        assert peer.spin_until(lambda: latest_level_is(peer, name, 0), 10.0), \
            latest_status(peer, name)
        # The publisher's process dies: no message says goodbye.
        feeder.kill()
        feeder.wait(timeout=30)
        feeder = None
        killed_at = time.monotonic()

        def stale_error():
            status = latest_status(peer, name)
            return (status is not None and status_level(status) == 2
                    and 'wheel_speed' in status.message and 'deflection' in status.message
                    and 'stale' in status.message)
        assert peer.spin_until(stale_error, 10.0), latest_status(peer, name)
        # Reported by the node's own timer, not by an input: within stale_timeout + 0.1 s + the
        # change throttle (0.1 s), plus delivery.
        assert time.monotonic() - killed_at < 5.0
        silent_from = len(wrenches)
        peer.spin_for(1.5)
        assert len(wrenches) == silent_from
        assert node.poll() is None
        # A new publisher (another process) appears: outputs resume, the status is OK again.
        feeder = start_feeder([ns], 100, 60)
        assert peer.spin_until(lambda: len(wrenches) >= silent_from + 50, 60.0)
        assert peer.spin_until(lambda: latest_level_is(peer, name, 0), 10.0), \
            latest_status(peer, name)
        assert latest_status(peer, name).message == 'publishing'
    finally:
        if feeder is not None:
            feeder.kill()
            feeder.wait(timeout=30)
        peer.close()
        assert node.stop() == 0, node.output()


def test_flood_keeps_memory_bounded_and_records_what_arrived(log_dir):
    ns, name = '/fl_flood', '/fl_flood/tire_shell_node'
    bag = log_dir / 'flood_bag'
    node = start_node(log_dir, namespace=ns, params={
        'stale_timeout': 30.0, 'record': True, 'record_path': str(bag)})
    peer = Peer('reliability_flood_peer')
    peer.collect(DiagnosticArray, '/diagnostics')
    wrenches = peer.collect(WrenchStamped, f'{ns}/tire_wrench')
    process = psutil.Process(node.pid)
    flood_s = 20.0
    try:
        assert peer.wait_for_graph(topics=[f'{ns}/tire_wrench'], timeout=60.0), node.output()
        feeder = start_feeder([ns], 0, flood_s, stall=True)
        assert feeder.stdout.readline().strip() == 'matched'
        samples = []
        start = time.monotonic()
        while feeder.poll() is None and time.monotonic() - start < flood_s + 30:
            samples.append((time.monotonic() - start, process.memory_info().rss))
            peer.spin_for(0.5)
        sent = feeder_report(feeder)['sent_per_wheel']
        peer.spin_for(1.5)  # the node's backlog (its bounded queue) drains
        status = latest_status(peer, name)
        values = key_values(status)
        received = int(values['wheel_speed_received'])
        published = int(values['outputs_published'])
        # Growth after the first quarter (table, DDS buffers and the first chunks are in).
        settled = [rss for t, rss in samples if t >= flood_s / 4]
        growth_mb = (settled[-1] - settled[0]) / 2**20
        peak_mb = max(rss for _t, rss in samples) / 2**20
        print(f'\nflood {flood_s:.0f} s: sent {sent} per topic ({sent / flood_s:.0f}/s), node '
              f'received {received} speeds, published {published}; RSS start '
              f'{samples[0][1] / 2**20:.1f} MiB, after 1/4 {settled[0] / 2**20:.1f}, end '
              f'{settled[-1] / 2**20:.1f}, peak {peak_mb:.1f}, growth {growth_mb:+.1f} MiB')
        assert sent / flood_s > 2000, 'the flood was not a flood (2x the 1 kHz design rate)'
        assert growth_mb < 16.0, samples
        assert peak_mb < samples[0][1] / 2**20 + 64.0, samples
        # It still answers after the flood.
        wrenches.clear()
        speed = peer.publisher(Float64, f'{ns}/wheel_speed')
        assert peer.publish_until([(speed, Float64(data=33.0))], lambda: wrenches, 20.0)
    finally:
        peer.close()
        assert node.stop(signal.SIGTERM) == 0, node.output()
    counts = check_finished_bag(bag)
    # What the node counted is what it wrote: every input and each output, nothing lost.
    assert counts[f'{ns}/wheel_speed'] >= received
    assert counts[f'{ns}/tire_wrench'] == counts[f'{ns}/tire_state'] >= published


@pytest.fixture
def tiny_disk(tmp_path):
    """Mount a 1 MiB tmpfs (root only) holding a filler file that can be deleted for space."""
    mount_point = tmp_path / 'tiny_disk'
    mount_point.mkdir()
    result = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=1m', 'tmpfs',
                             str(mount_point)], capture_output=True, text=True)
    if result.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here ({result.stderr.strip()}); '
                    'test_node_modes covers the file-size-limit variant')
    try:
        filler = mount_point / 'filler'
        filler.write_bytes(b'\0' * 640 * 1024)
        yield mount_point, filler
    finally:
        subprocess.run(['umount', '-l', str(mount_point)], check=False)


def test_disk_full_keeps_publishing_and_leaves_a_repairable_bag(log_dir, tiny_disk):
    mount_point, filler = tiny_disk
    ns, name = '/df', '/df/tire_shell_node'
    bag = mount_point / 'bag'
    node = start_node(log_dir, namespace=ns, params={
        'stale_timeout': 30.0, 'record': True, 'record_path': str(bag)})
    peer = Peer('reliability_disk_peer')
    peer.collect(DiagnosticArray, '/diagnostics')
    wrenches = peer.collect(WrenchStamped, f'{ns}/tire_wrench')
    feeder = None
    try:
        feeder = start_feeder([ns], 1000, 60)

        def recording_failed():
            status = latest_status(peer, name)
            return (status is not None and status_level(status) == 1
                    and 'recording' in status.message and 'failed' in status.message)
        assert peer.spin_until(recording_failed, 60.0), (latest_status(peer, name),
                                                         node.output())
        status = latest_status(peer, name)
        assert 'free disk space' in status.message
        assert key_values(status)['recording'].startswith(f'failed: {bag}')
        assert 'No space left on device' in key_values(status)['recording']
        before = len(wrenches)
        peer.spin_for(1.0)
        assert len(wrenches) > before + 200, 'outputs stopped when the disk filled up'
    finally:
        if feeder is not None:
            feeder.kill()
            feeder.wait(timeout=30)
        peer.close()
        code = node.stop(signal.SIGTERM)
    assert code == 0, node.output()
    # Full disk: the bag cannot be finished in place, but what reached it reads back.
    with BagReader(bag) as reader:
        kept = sum(1 for _ in reader.messages())
    assert kept > 0
    # Free space, repair: a whole bag.
    filler.unlink()
    repair = subprocess.run([os.path.join(os.path.dirname(sys.executable), 'tire-shell'),
                             'bag', 'repair', str(bag), '--no-keep-original'],
                            capture_output=True, text=True, env=ros_env(), timeout=120)
    assert repair.returncode == 0, repair.stderr
    counts = check_finished_bag(bag)
    assert sum(counts.values()) == kept


SIGNAL_SEED = 8


def test_sigint_and_sigterm_at_random_moments_finish_the_bag(log_dir):
    rng = random.Random(SIGNAL_SEED)
    plan = [(f'/sg{i}', sig, rng.uniform(0.2, 3.0))
            for i, sig in enumerate([signal.SIGINT, signal.SIGTERM] * 2)]
    nodes = {ns: start_node(log_dir, namespace=ns, params={
        'stale_timeout': 30.0, 'record': True, 'record_path': str(log_dir / f'bag{ns[1:]}')})
        for ns, _sig, _delay in plan}
    peer = Peer('reliability_signal_peer')
    outputs = {ns: peer.collect(WrenchStamped, f'{ns}/tire_wrench') for ns in nodes}
    feeder = start_feeder(list(nodes), 500, 60)
    try:
        assert peer.spin_until(lambda: all(len(o) >= 20 for o in outputs.values()), 60.0), \
            {ns: n.output()[-500:] for ns, n in nodes.items()}
        started = time.monotonic()
        codes = {}
        for ns, sig, delay in sorted(plan, key=lambda p: p[2]):
            peer.spin_for(max(0.0, started + delay - time.monotonic()))
            nodes[ns].process.send_signal(sig)
        for ns, sig, _delay in plan:
            codes[ns] = nodes[ns].stop(sig)
    finally:
        feeder.kill()
        feeder.wait(timeout=30)
        peer.close()
        for node in nodes.values():
            node.stop()
    for ns, sig, delay in plan:
        output = nodes[ns].output()
        # rclpy's wait-set race on shutdown (forced in test_reliability_interrupt.py) is
        # handled as the shutdown it is: every stop is clean.
        assert codes[ns] == 0 and 'Traceback' not in output, (sig, output)
        counts = check_finished_bag(log_dir / f'bag{ns[1:]}')
        assert counts[f'{ns}/wheel_speed'] >= 20
        # Each speed the node took gave one of each output (before it was told to stop).
        assert counts[f'{ns}/tire_wrench'] == counts[f'{ns}/tire_state'] == counts[
            f'{ns}/patch_edges']


def test_first_burst_after_start_up_is_not_dropped(log_dir):
    ns, name = '/wu', '/wu/tire_shell_node'
    node = start_node(log_dir, namespace=ns, params={'stale_timeout': 30.0})
    peer = Peer('reliability_warmup_peer')
    peer.collect(DiagnosticArray, '/diagnostics')
    qos = 1000  # the publisher keeps every sample: a loss is the node's queue overflowing
    speed = peer.publisher(Float64, f'{ns}/wheel_speed', qos)
    deflection = peer.publisher(Float64, f'{ns}/deflection', qos)

    def received(key):
        status = latest_status(peer, name)
        return int(key_values(status).get(key, 0)) if status is not None else 0
    try:
        # Match both inputs both ways without a lookup: a speed with no deflection yet is only
        # "waiting", a deflection alone is only stored.
        assert peer.publish_until([(speed, Float64(data=30.0))],
                                  lambda: received('wheel_speed_received') > 0, 60.0)
        assert peer.publish_until([(deflection, Float64(data=0.02))],
                                  lambda: received('deflection_received') > 0, 30.0)
        primed = received('wheel_speed_received')
        assert received('outputs_published') == 0
        burst = 300
        start = time.monotonic()
        for i in range(burst):  # 1 kHz, 0.3 s: what a wheel encoder sends
            speed.publish(Float64(data=30.0 + 0.01 * i))
            delay = start + (i + 1) * 1e-3 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        peer.spin_until(lambda: received('wheel_speed_received') >= primed + burst, 5.0)
        peer.spin_for(1.2)  # the periodic status after the burst
        got = received('wheel_speed_received') - primed
        assert got == burst, f'{burst - got} of {burst} speeds lost after start-up'
        assert received('outputs_published') == burst
    finally:
        peer.close()
        assert node.stop() == 0, node.output()

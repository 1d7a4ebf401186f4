"""
A plausible 4-wheel drive as wheel speed and deflection topics, for demos and tests.

The car accelerates from rest to 120 km/h, cruises (with one gentle lane change), brakes to rest
and stands. Each wheel (namespaces ``/fl /fr /rl /rr``) publishes ``<ns>/wheel_speed`` [rad/s]
and ``<ns>/deflection`` [m] as std_msgs/Float64. The deflection is the static deflection of the
7.50x14 tire scaled by the wheel's load (tire as a linear spring), with

- longitudinal load transfer m·a·h/L (nose down when braking, squat when accelerating),
- lateral load transfer m·a_y·h/track during the lane change (a little roll),
- road roughness: a seeded random road profile per wheel track, met by the rear wheels one
  wheelbase after the front ones, low-pass filtered by the tire.

Wheel speed is V / r_roll with rolling radius r_roll = a0 − δ/3, plus a little slip when driving
(front-wheel drive) or braking, and sensor noise. Everything is seeded: same inputs, same bag.
"""

import numpy as np

from tire_shell_ros.bag.cdr import encode_float64
from tire_shell_ros.bag.writer import BagWriter

WHEELS = ('fl', 'fr', 'rl', 'rr')
OUTER_RADIUS_M = 0.339  # a0 of the report's 7.50x14 tires (13.35 in)
VEHICLE = {
    'mass_kg': 1500.0,
    'cg_height_m': 0.55,
    'wheelbase_m': 2.70,
    'track_m': 1.50,
    'front_share': 0.55,  # static weight on the front axle
    'static_deflection_front_m': 0.0245,  # theta0 = acos(1 - d/a0) = 0.383 rad
    'static_deflection_rear_m': 0.0222,  # theta0 = 0.364 rad
}
START_TIME_NS = 1_700_000_000_000_000_000
G_MPS2 = 9.80665


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def speed_profile(t_s):
    """Vehicle speed [m/s] at times ``t_s`` [s]: rest, 0→120 km/h, cruise, brake, rest."""
    v_max = 120.0 / 3.6
    accel = _smoothstep((t_s - 2.0) / 20.0)  # 2 s .. 22 s
    brake = _smoothstep((t_s - 36.0) / 16.0)  # 36 s .. 52 s
    return v_max * (accel - brake).clip(0.0, None)


def _road_profile(rng, length_m, step_m):
    """Road height [m] on a distance grid: filtered white noise, roughly an ISO 8608 A-B road."""
    n = int(length_m / step_m) + 2
    white = rng.standard_normal(n)
    # Two first-order low-pass passes with a ~3 m correlation length, done by FFT (no loop).
    freq = np.fft.rfftfreq(n, d=step_m)
    shaped = np.fft.irfft(np.fft.rfft(white) / (1.0 + (freq * 3.0) ** 2), n)
    shaped *= 0.004 / shaped.std()  # 4 mm rms road height
    return np.arange(n) * step_m, shaped


def generate(*, duration_s=60.0, rate_hz=200.0, seed=7, start_time_ns=START_TIME_NS):
    """
    Compute the drive.

    Returns
    -------
    dict
        ``t_ns`` (int64 log times), ``speed_mps``, and per wheel ``<ns>``:
        ``{'wheel_speed_rad_s': array, 'deflection_m': array}``.

    """
    rng = np.random.default_rng(seed)
    count = int(round(duration_s * rate_hz))
    t_s = np.arange(count) / rate_hz
    v = speed_profile(t_s)
    a_x = np.gradient(v, t_s)
    distance = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t_s))))
    # One lane change at cruise: a full sine of lateral acceleration, 1.5 m/s^2 peak.
    lane = (t_s >= 26.0) & (t_s <= 30.0)
    a_y = np.where(lane, 1.5 * np.sin(2.0 * np.pi * (t_s - 26.0) / 4.0), 0.0)

    car = VEHICLE
    weight_n = car['mass_kg'] * G_MPS2
    long_transfer = car['mass_kg'] * a_x * car['cg_height_m'] / car['wheelbase_m']  # axle [N]
    lat_transfer = car['mass_kg'] * a_y * car['cg_height_m'] / car['track_m']  # whole car [N]
    static_axle = {'f': car['front_share'] * weight_n, 'r': (1.0 - car['front_share']) * weight_n}
    static_defl = {'f': car['static_deflection_front_m'], 'r': car['static_deflection_rear_m']}
    front_lat_share = car['front_share']

    road_x, road_left = _road_profile(rng, distance[-1] + car['wheelbase_m'] + 10.0, 0.05)
    _, road_right = _road_profile(rng, distance[-1] + car['wheelbase_m'] + 10.0, 0.05)
    out = {'t_ns': start_time_ns + np.round(t_s * 1e9).astype(np.int64), 'speed_mps': v}
    for wheel in WHEELS:
        axle, side = wheel[0], wheel[1]
        sign_axle = -1.0 if axle == 'f' else 1.0  # braking (a_x < 0) loads the front
        sign_side = 1.0 if side == 'r' else -1.0  # a left turn (a_y > 0) loads the right side
        lat_share = front_lat_share if axle == 'f' else 1.0 - front_lat_share
        load = (0.5 * static_axle[axle] + sign_axle * 0.5 * long_transfer
                + sign_side * 0.5 * lat_share * lat_transfer)
        # The rear wheels see the front wheels' road one wheelbase later.
        x = distance + (car['wheelbase_m'] if axle == 'f' else 0.0)
        road = np.interp(x, road_x, road_left if side == 'l' else road_right)
        # The tire takes about a quarter of the road input as extra deflection (spring in
        # series with the suspension); at rest the road does not change.
        deflection = static_defl[axle] * load / (0.5 * static_axle[axle]) + 0.25 * road
        slip = np.where(a_x > 0, 0.02 * a_x / 3.0 if axle == 'f' else 0.0, 0.015 * a_x / 5.0)
        omega = v * (1.0 + slip) / (OUTER_RADIUS_M - deflection / 3.0)
        omega = omega + rng.normal(0.0, 0.02, count) * (v > 0.1)
        # Sensor resolution (1e-4 rad/s, 1 um) also keeps the committed bag small.
        out[wheel] = {'wheel_speed_rad_s': np.round(omega.clip(0.0, None), 4),
                      'deflection_m': np.round(deflection, 6)}
    return out


def write_sample_drive(bag_dir, *, duration_s=60.0, rate_hz=200.0, seed=7, overwrite=False,
                       compression='zstd'):
    """Write the drive as a bag (8 topics, time-ordered). Returns the number of messages."""
    drive = generate(duration_s=duration_s, rate_hz=rate_hz, seed=seed)
    t_ns = drive['t_ns']
    series = []
    for k, wheel in enumerate(WHEELS):
        # Sensors are not simultaneous: stagger each stream by a few microseconds.
        series.append((f'/{wheel}/wheel_speed', t_ns + 10_000 * k,
                       encode_float64(drive[wheel]['wheel_speed_rad_s'])))
        series.append((f'/{wheel}/deflection', t_ns + 10_000 * k + 5_000,
                       encode_float64(drive[wheel]['deflection_m'])))
    custom = {'generator': 'tire_shell_ros.bag.sample_drive', 'seed': str(seed),
              'rate_hz': str(rate_hz), 'duration_s': str(duration_s)}
    with BagWriter(bag_dir, compression=compression, overwrite=overwrite,
                   custom_data=custom, compression_level=19, chunk_size=4 * 1024 * 1024,
                   max_chunk_duration_ns=0) as writer:
        for topic, _times, _datas in series:
            writer.add_topic(topic, 'std_msgs/msg/Float64')
        times = np.concatenate([s[1] for s in series])
        which = np.concatenate([np.full(len(s[1]), i) for i, s in enumerate(series)])
        index = np.concatenate([np.arange(len(s[1])) for s in series])
        order = np.argsort(times, kind='stable')
        write = writer.write
        for i, j, log_time in zip(which[order].tolist(), index[order].tolist(),
                                  times[order].tolist()):
            topic, _times, datas = series[i]
            write(topic, datas[j], log_time)
        return writer.message_count

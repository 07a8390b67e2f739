#!/usr/bin/env python3
"""Writes the example trajectory files of data/trajectories/ (standard library only).

- circle-stop.csv: the circle of data/scenarios/circle-stop.toml (R = 2 m, 2.7 m/s, quintic
  ramps, stop at 10 s) sampled at 50 Hz as a `t,x,y` table.
- figure8.csv: the figure-eight of data/scenarios/figure8.toml as Crazyswarm / uav_trajectories
  polynomial pieces (`Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7`), one piece per 0.5 s:
  degree-7 Hermite pieces matching r, r', r'', r''' at both ends (z and yaw zero), relative to
  the start point as Crazyflie trajectories are.

Run from the repository root: python3 scripts/make-trajectory-examples.py
"""

import math


def quintic(tau):
    t = min(max(tau, 0.0), 1.0)
    return (t**3 * (10 - 15 * t + 6 * t * t), 30 * t * t * (1 - 2 * t + t * t),
            60 * t * (1 - 3 * t + 2 * t * t))


def quintic_integral(tau):
    t = min(max(tau, 0.0), 1.0)
    return t**4 * (2.5 - 3 * t + t * t)


def phase(t, omega, start, ramp, stop, ramp_down):
    """phi, phi', phi'' of a quintic ramp-up, cruise, ramp-down and hold."""
    def running(t):
        u = max(t - start, 0.0)
        if u < ramp:
            s, ds, _ = quintic(u / ramp)
            return omega * ramp * quintic_integral(u / ramp), omega * s, omega * ds / ramp
        return omega * (ramp / 2 + (u - ramp)), omega, 0.0
    if t < stop:
        return running(t)
    phi_stop = running(stop)[0]
    u = t - stop
    if u >= ramp_down:
        return phi_stop + omega * ramp_down / 2, 0.0, 0.0
    tau = u / ramp_down
    s, ds, _ = quintic(tau)
    return (phi_stop + omega * ramp_down * (tau - quintic_integral(tau)), omega * (1 - s),
            -omega * ds / ramp_down)


def circle_table():
    omega = 2.7 / 2.0
    lines = ["# The circle of data/scenarios/circle-stop.toml sampled at 50 Hz (m, s).", "t,x,y"]
    for k in range(0, 16 * 50 + 1):
        t = k / 50
        phi = phase(t, omega, 1.0, 4.0, 10.0, 4.0)[0]
        lines.append(f"{t:.2f},{2 * math.cos(phi):.9f},{2 * math.sin(phi):.9f}")
    return "\n".join(lines) + "\n"


def figure8(t):
    """x, y and three derivatives (jerk by central difference) of the figure-eight."""
    a, b, omega = 1.5, 0.75, 2 * math.pi / 8.0

    def at(t):
        phi, dphi, ddphi = phase(t, omega, 1.0, 2.0, 11.0, 2.0)
        s1, c1, s2, c2 = math.sin(phi), math.cos(phi), math.sin(2 * phi), math.cos(2 * phi)
        return ((a * s1, b * s2), (a * c1 * dphi, 2 * b * c2 * dphi),
                (a * (c1 * ddphi - s1 * dphi**2), b * (2 * c2 * ddphi - 4 * s2 * dphi**2)))

    p, v, acc = at(t)
    h = 1e-5
    jerk = tuple((u - w) / (2 * h) for u, w in zip(at(t + h)[2], at(t - h)[2]))
    return p, v, acc, jerk


def solve(m, rhs):
    n = len(rhs)
    m = [row[:] + [r] for row, r in zip(m, rhs)]
    for i in range(n):
        pivot = max(range(i, n), key=lambda r: abs(m[r][i]))
        m[i], m[pivot] = m[pivot], m[i]
        for r in range(n):
            if r != i:
                f = m[r][i] / m[i][i]
                m[r] = [x - f * y for x, y in zip(m[r], m[i])]
    return [m[i][n] / m[i][i] for i in range(n)]


def hermite7(d0, d1, h):
    """Coefficients c0..c7 with the value and 3 derivatives d0 at 0 and d1 at h."""
    rows, rhs = [], []
    for tau, d in ((0.0, d0), (h, d1)):
        for order in range(4):
            row = []
            for k in range(8):
                if k < order:
                    row.append(0.0)
                else:
                    row.append(math.factorial(k) / math.factorial(k - order) * tau ** (k - order))
            rows.append(row)
            rhs.append(d[order])
    return solve(rows, rhs)


def figure8_pieces():
    names = ["Duration"] + [f"{axis}^{k}" for axis in ("x", "y", "z", "yaw") for k in range(8)]
    lines = [",".join(names)]
    h = 0.5
    for k in range(int(15 / h)):
        t0, t1 = k * h, (k + 1) * h
        e0, e1 = figure8(t0), figure8(t1)
        fields = [f"{h}"]
        for axis in range(2):
            c = hermite7([e0[o][axis] for o in range(4)], [e1[o][axis] for o in range(4)], h)
            fields += [f"{x:.12g}" for x in c]
        fields += ["0"] * 16
        lines.append(",".join(fields))
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    with open("data/trajectories/circle-stop.csv", "w") as f:
        f.write(circle_table())
    with open("data/trajectories/figure8.csv", "w") as f:
        f.write(figure8_pieces())
    phi_end = phase(100.0, 2.7 / 2.0, 1.0, 4.0, 10.0, 4.0)[0]
    print(f"circle-stop ends at ({2 * math.cos(phi_end):.9f}, {2 * math.sin(phi_end):.9f})")

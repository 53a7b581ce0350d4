"""Outer loop (Sec. III.C.2): position control through cyclic attitude references.

With the inner loop tracking (phi_d, theta_d, r_d), Eqs. (28)-(32) reduce the
translational dynamics to decoupled double integrators with drag,

    x'' = uu1 - (k_t/m) x',   y'' = uu2 - (k_t/m) y'   (Eqs. 32a-b, after Eq. 31)
    z'' = u~3 - (k_t/m) z' - g                         (Eq. 30f)

Each axis gets a PID with drag compensation, a = kp e - kd v + ki int(e) +
(k_t/m) v, so that the loop is s^3 + kd s^2 + kp s + ki = (s + w)^3: one
bandwidth parameter per axis, no overshoot of a critically damped cubic,
integral action against model errors (the small-angle inversion, the
gyroscopic moment).  Why not LQR: with drag compensated the plant is a pure
double integrator per axis, for which LQR reduces to a PD/PID with the same
structure; pole placement states the bandwidth directly.

Bandwidths below the tilt loop of the parked-rotor inner design and below
the spin rate (1.96 rad/s): w_xy = 0.2 rad/s (0.4 before the robustness
campaigns, 0.25 before the weak-coupling finding of docs/robustness.md: a
true vehicle whose net gyroscopic coupling is a tenth of the design's
tracks tilt on its lost axis so slowly that 0.25 rad/s ends in a slow
limit cycle); the altitude loop is faster, w_z = 1.3 rad/s (1.0 before
the heavy side of docs/robustness.md: a vehicle heavier than the model
needs its trim within a second), because the
spin and the thrust are one input (u_f = tau_r / d at the hover) and braking
an over-fast spin costs altitude that must be won back quickly (a slower z
loop crashes from Table 3, docs/outer_loop.md).  Set points are bounded:
|phi_d|, |theta_d| <= 0.15 rad (0.25 before the robustness campaigns; small-angle Eq. 28 within 1%),
u~3 within +-30% of g (the spin within 30% of r_bar) and below 2 f_max / m;
the integrators stop while a set point saturates (conditional integration),
and the horizontal ones also farther than int_zone_xy from the target (1 m:
the integral trims model errors near the set point; integrated over a
failure's tens of metres of sideways excursion it overshoots the return,
docs/robustness.md).

The rotation of Eq. (31) uses the measured yaw without phase advance: an
Earth-fixed tilt is an exact zero-input motion of the spinning vehicle
(p = q = 0), so the state-feedback inner loop tracks it without lag.  A
tilt fixed in the spinning frame is the opposite: one torque axis cannot
hold an arbitrary one, and a set point that stays fixed there (the error
of an orbit that turns with the spin) can hold the vehicle in that orbit.
The set points therefore pass a first-order high-pass in the spinning frame at
ref_washout = 0.1 rad/s, twenty times below the hover spin, where an
Earth-fixed set point turns (docs/robustness.md, "A washout in the spinning
frame").
"""
from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class OuterLoopDesign:
    w_xy: float = 0.2          # rad/s (0.25 before the weak-coupling finding, 0.4 before the campaigns)
    w_z: float = 1.3           # rad/s (1.0 before the heavy side of docs/robustness.md)
    tilt_ref_max: float = 0.15  # rad (0.25 before the robustness campaigns)
    period: float = 0.01       # s (100 Hz)
    spin_band: float = 0.4     # |u~3/g - 1| <= 0.4: spin set point within 40% of r_bar (0.3 before the scheduling)
    trim_band: float = 0.8     # |integral part of u~3| <= 0.8 g: the hover spin's trim range (0.6 before
                               # the schedule reached rho = 1.6)
    spin_slew: float = 0.5     # rad/s^2: braking an over-fast spin at the hand-over (0: a step)
    # the heavy side (docs/robustness.md, "The heavy side"): while the altitude loop's
    # integrand asks for more lift (below the target, or sinking faster than the
    # descent's limit) the trim rises through the spin band's top (False before);
    # spin_hold: while the altitude loop asks for more lift the slew holds the
    # measured spin instead of braking it (on at 3258cb6; with the trim rising while
    # sinking and the designs at 1.45 and 1.6 it changes no campaign flight measured
    # and loses the ideal flight at rho = 1.7, so it is off)
    spin_hold: bool = False
    trim_rise: bool = True
    v_max_xy: float = 0.0      # m/s: horizontal speed limit of the position loop (0: none)
    v_max_z: float = 1.0       # m/s: vertical speed limit (0: none)
    descent_accel: float = 0.3  # m/s^2: far above the target, descend at up to sqrt(2 a e) (0: none)
    int_zone_xy: float = 1.0   # m: horizontal integrators run only this close to the target (0: always;
                               # 2 m before "The integrators' zone, narrowed" of docs/robustness.md)
    # rad/s: the tilt set points' washout in the spinning frame, a high-pass at this
    # corner far below the hover spin (0: off; docs/robustness.md, "A washout in the
    # spinning frame"): an arbitrary set point fixed in the spinning frame cannot be held,
    # and one can lock the vehicle into an orbit that turns with the spin
    ref_washout: float = 0.1
    # the fault-tolerant inner loop scheduled on the hover spin (docs/robustness.md):
    # designs at these hover-spin ratios rho (the design vehicle with k_r / rho),
    # with the propellers' gyroscopic moment in A_r; (1.0,) and False: one fixed design.
    # 1.3, then 1.45 and 1.6 for the heavy side of tolerance20 (docs/robustness.md,
    # the current controller)
    schedule: tuple = (0.85, 1.0, 1.15, 1.3, 1.45, 1.6)
    schedule_hysteresis: float = 0.02   # rho past the bound between two designs by this
    # the hover-spin ratio between each two neighbouring designs at which the
    # controller moves from one to the other (widened by the hysteresis), one per
    # neighbouring pair, or None: the midpoints.  The lightest design takes over
    # only below 0.88 (the midpoint 0.925 before; docs/robustness.md, "A washout in
    # the spinning frame, and the lightest design's reach"), the others at the midpoints
    schedule_bounds: object = (0.88, 1.075, 1.225, 1.375, 1.525)
    gyroscopic: bool = True
    # the propellers' gyroscopic moment designed at this multiple of the design
    # vehicle's: a design for a weaker net coupling than the model's (on the paper's
    # vehicle the blades take 75 % of the body's term, so at 1.3 the design at
    # rho = 1 leans on 2.4 % of it; docs/robustness.md, "Designing for a weaker
    # coupling"; 1.0 before).  One number for every scheduled design, or one per
    # design: the lightest (rho = 0.85), whose body term is smallest, at 1.5
    # (1.3 before "The heavy side, continued" of docs/robustness.md)
    gyro_scale: object = (1.5, 1.3, 1.3, 1.3, 1.3, 1.3)
    # off: measured, not landed (docs/robustness.md, "Tried"): a saturating working
    # pair keeps the kept torque, not the collective, above (1 - thrust_margin) f_max
    torque_priority: bool = False
    thrust_margin: float = 0.1
    # the working pair's thrust ceiling learned in flight (docs/robustness.md, "A thrust
    # ceiling learned in flight"): after a healthy flight that measured the weight the
    # rotors carry, the vertical speed's shortfall against the thrust model while the
    # pair sits steady and high lowers the ceiling the thrust model clips at and the
    # pair shifts below (keeping its difference); off: the model's f_max throughout
    thrust_ceiling: bool = True
    ceiling_window: float = 0.1    # s: one judgement per window (a whole number of outer periods)
    ceiling_check: float = 0.75    # of f_max: the pair's higher model thrust above which it is judged
    ceiling_shortfall: float = 0.5  # N of total thrust: below this, noise and model error
    ceiling_steady: float = 0.1    # N: the pair's model moved less than this over the window
    ceiling_floor: float = 0.7     # of f_max: the ceiling never goes lower
    ceiling_leak: float = 0.1      # N/s: the ceiling creeps back up while nothing falls short
    weight_time: float = 0.25      # s: the healthy weight's low-pass (trusted after twice this of healthy flight)
    # the hover trim started from that weight at the hand-over, for a vehicle lighter
    # than the model (docs/robustness.md, "The weight's trim"); needs thrust_ceiling,
    # whose weight it is
    weight_trim: bool = True
    # rotors 2 and 4 flown in the frame reflected across y = -x by the loops of
    # rotors 1 and 3, where the lost axis is the pitch, the middle ZYX angle,
    # as it is for rotors 1 and 3 (docs/robustness.md, "The lost axis as the pitch")
    pitch_frame: bool = True

    def gyro_scales(self):
        """The blades' scale of each scheduled design (validated): ``gyro_scale``
        for every design, or its entries one per design of ``schedule``."""
        g = self.gyro_scale
        scales = tuple(g) if isinstance(g, (tuple, list)) else (g,) * len(self.schedule)
        if len(scales) != len(self.schedule):
            raise ValueError(f"gyro_scale must be one number or one per scheduled design "
                             f"({len(self.schedule)}), got {g!r}")
        for x in scales:
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not (math.isfinite(x) and x >= 0.0):
                raise ValueError(f"gyro_scale must be finite numbers >= 0, got {g!r}")
        return tuple(float(x) for x in scales)

    def schedule_thresholds(self):
        """The bound between each two neighbouring designs of ``schedule``
        (validated): ``schedule_bounds``, or the midpoints when it is None."""
        sched = tuple(float(r) for r in self.schedule)
        mids = tuple((a + b) / 2 for a, b in zip(sched, sched[1:]))
        b = self.schedule_bounds
        if b is None:
            return mids
        bounds = tuple(b) if isinstance(b, (tuple, list)) else None
        if bounds is None or len(bounds) != len(mids):
            raise ValueError(f"schedule_bounds must be None (the midpoints) or one per neighbouring "
                             f"pair of designs ({len(mids)}), got {b!r}")
        h = self.schedule_hysteresis
        for lo, x, hi in zip(sched, bounds, sched[1:]):
            if (isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
                    or not lo + h < x < hi - h):
                raise ValueError(f"each of schedule_bounds must lie between its two designs, farther "
                                 f"than the hysteresis ({h:g}) from both, got {b!r}")
        return tuple(float(x) for x in bounds)

    def gains(self):
        """PID gains of (s + w)^3 per axis, in the C configuration's names."""
        wx, wz = self.w_xy, self.w_z
        return {"kp_xy": 3 * wx ** 2, "kd_xy": 3 * wx, "ki_xy": wx ** 3,
                "kp_z": 3 * wz ** 2, "kd_z": 3 * wz, "ki_z": wz ** 3,
                "tilt_ref_max": self.tilt_ref_max, "outer_period": self.period,
                "spin_band": self.spin_band, "trim_band": self.trim_band, "spin_slew": self.spin_slew,
                "pv_xy": wx, "pv_z": wz, "v_max_xy": self.v_max_xy, "v_max_z": self.v_max_z,
                "descent_accel": self.descent_accel,
                "int_zone_xy": self.int_zone_xy, "ref_washout": self.ref_washout}

    def check_rate(self, rate_hz):
        """Refuse a controller rate too slow for the weight's estimate: its time
        constant ``weight_time`` must be at least half a sample (cheap: the
        command line checks it before any design work)."""
        if 2.0 * self.weight_time * rate_hz < 1.0:
            raise ValueError(f"controller rate {rate_hz:g} Hz is too slow for the weight's estimate: its "
                             f"weight_time ({self.weight_time:g} s) must be at least half a sample "
                             f"({0.5 / rate_hz:g} s at {rate_hz:g} Hz; >= {0.5 / self.weight_time:g} Hz)")

    def ceiling(self, f_max, rate_hz, outer_every, f_min=0.0):
        """The learned ceiling's C configuration (validated; one-line ValueError):
        the rl_design.ceil_* fields for a vehicle of ``f_min``..``f_max`` flown
        at ``rate_hz`` with the outer loop every ``outer_every`` samples."""
        if not isinstance(self.weight_trim, bool):
            raise ValueError(f"weight_trim must be True or False, got {self.weight_trim!r}")
        if not self.thrust_ceiling:
            if self.weight_trim:
                raise ValueError("weight_trim needs thrust_ceiling: the weight it starts the trim "
                                 "from is the ceiling's measurement (set both False)")
            return {"ceil_enable": 0, "weight_trim": 0}
        if self.weight_trim and not self.trim_band > 0:
            raise ValueError(f"weight_trim needs a trim band (trim_band > 0), got {self.trim_band!r}")
        for name in ("ceiling_window", "ceiling_check", "ceiling_shortfall", "ceiling_steady",
                     "ceiling_floor", "ceiling_leak", "weight_time"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, numbers.Real) or not (math.isfinite(x) and x > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {x!r}")
        if not self.ceiling_floor < self.ceiling_check <= 1.0:
            raise ValueError(f"the ceiling's floor ({self.ceiling_floor:g}) must lie below its check "
                             f"({self.ceiling_check:g}), at most 1 (fractions of f_max)")
        if self.ceiling_floor * f_max < f_min:
            raise ValueError(f"the ceiling's floor ({self.ceiling_floor:g} f_max = "
                             f"{self.ceiling_floor * f_max:g} N) must not lie below f_min ({f_min:g} N)")
        for name, top in (("ceiling_window", 10.0), ("weight_time", 60.0)):
            if getattr(self, name) > top:
                raise ValueError(f"{name} must be at most {top:g} s, got {getattr(self, name)!r}")
        self.check_rate(rate_hz)
        Ts = 1.0 / rate_hz
        block = outer_every * max(1, int(round(self.ceiling_window * rate_hz / outer_every)))
        return {"ceil_enable": 1, "ceil_block": block, "ceil_start": outer_every // 2,
                "ceil_span": block * Ts,
                "ceil_check": self.ceiling_check * f_max, "ceil_shortfall": self.ceiling_shortfall,
                "ceil_steady": self.ceiling_steady, "ceil_floor": self.ceiling_floor * f_max,
                "ceil_leak": self.ceiling_leak * block * Ts,
                "ceil_w_alpha": min(1.0, Ts / self.weight_time),
                "ceil_w_samples": int(round(2.0 * self.weight_time * rate_hz)),
                "weight_trim": int(self.weight_trim)}

    def as_dict(self):
        return asdict(self)

    @classmethod
    def legacy(cls):
        """The outer loop before the robustness campaigns (docs/robustness.md):
        w_xy 0.4 rad/s, tilt 0.25 rad, no speed limit, the integral inside the
        spin band, the spin set point stepping at the hand-over, the
        horizontal integrators running everywhere."""
        return cls(w_xy=0.4, tilt_ref_max=0.25, spin_band=0.3, trim_band=0.0, spin_slew=0.0,
                   v_max_z=0.0, descent_accel=0.0, int_zone_xy=0.0, schedule=(1.0,), gyroscopic=False, torque_priority=False,
                   pitch_frame=False, spin_hold=False, trim_rise=False, w_z=1.0, gyro_scale=1.0,
                   schedule_bounds=None, ref_washout=0.0, thrust_ceiling=False, weight_trim=False)

    @classmethod
    def fixed(cls):
        """The defaults with one fixed inner-loop design at the model's r_bar,
        without the propellers' gyroscopic moment, with the 1 m/s descent
        throughout and the spin band of 0.3: the controller before the
        hover-spin scheduling (docs/robustness.md), with its 0.25 rad/s
        horizontal loop, every failed rotor flown by its own law."""
        return cls(schedule=(1.0,), gyroscopic=False, descent_accel=0.0, spin_band=0.3, w_xy=0.25,
                   pitch_frame=False, spin_hold=False, trim_rise=False, w_z=1.0, gyro_scale=1.0,
                   trim_band=0.6, int_zone_xy=2.0, schedule_bounds=None, ref_washout=0.0,
                   thrust_ceiling=False, weight_trim=False)


MIXERS = ("priority", "clip")


@dataclass(frozen=True)
class NominalDesign:
    """The healthy quadrotor's controller (before the failure): PD gains on the
    derived feedback linearization of (phi, theta, psi, z) (derive/nominal.py)
    and a PD position loop with small-angle attitude set points."""

    w_att: float = 15.0   # rad/s, critically damped roll and pitch (30 before the robustness
                          # campaigns: with 0-30 ms of motor lag it loses 13 of 40 healthy flights)
    w_pos: float = 1.0    # rad/s, critically damped position and altitude
    w_yaw: float = 2.0    # rad/s: yaw authority is small (tau_r = d (f1 - f2 + f3 - f4))
    w_int: float = 0.3    # rad/s: integral action of the position loops (0: PD only)
    # the boost: a stiffer attitude loop while the attitude departs fast from its set
    # point (a stopped rotor before the hand-over: the faster the partner rotor is cut,
    # the less the lost axis spins up; docs/robustness.md, "The healthy law before
    # the hand-over")
    w_att_boost: float = 30.0   # rad/s: its natural frequency (kp = w^2)
    boost_damping: float = 2.5  # its damping ratio (kd = 2 zeta w = 150 /s): a rate loop more
                                # than an angle loop; with 30 ms motors 15.6 deg of phase margin,
                                # as the critically damped boost before (bench/boost_margins.py)
    boost_rate: float = 0.35    # rad/s: Euler rate above which it engages (0: never); off
                                # again once max(|p|, |q|) < half of it
    boost_departing: bool = True  # engage only while the rate moves the angle away from its
                                  # set point (False: on any large rate, manoeuvres included)
    # saturation of the healthy command: "priority" (the collective and the tilt
    # torques first, yaw last; with one side out of range the collective gives
    # way) or "clip" (each rotor clipped on its own)
    mixer: str = "priority"
    # vertical speed limits of the healthy altitude loop (0: none): PX4's defaults
    # (MPC_Z_VEL_MAX_UP 3 m/s, MPC_Z_VEL_MAX_DN 1 m/s; 1 m/s both ways, the fault-
    # tolerant loop's v_max_z, before the fast climbs of docs/robustness.md)
    v_up: float = 3.0           # m/s
    v_down: float = 1.0         # m/s

    @classmethod
    def legacy(cls):
        """The healthy law before the robustness campaigns: 30 rad/s attitude, PD
        position, no vertical speed limit."""
        return cls(w_att=30.0, w_int=0.0, boost_rate=0.0, v_up=0.0, v_down=0.0, mixer="clip")

    @classmethod
    def fixed(cls):
        """The healthy law of the controller before the hover-spin scheduling:
        the defaults of then: 1 m/s climbs and descents, the boost critically
        damped on any body rate above 1 rad/s, each rotor clipped on its own."""
        return cls(v_up=1.0, v_down=1.0, boost_damping=1.0, boost_rate=1.0, boost_departing=False,
                   mixer="clip")

    def gains(self):
        """PD attitude gains; position and altitude PID with the characteristic
        polynomial (s + w_pos)^2 (s + w_int) (PD at (s + w_pos)^2 when w_int = 0)."""
        w, wi = self.w_pos, self.w_int
        kp, kd, ki = w ** 2 + 2 * w * wi, 2 * w + wi, w ** 2 * wi
        if self.mixer not in MIXERS:
            raise ValueError(f"NominalDesign.mixer must be one of {', '.join(MIXERS)}, got {self.mixer!r}")
        z = self.boost_damping
        if isinstance(z, bool) or not isinstance(z, numbers.Real) or not (math.isfinite(z) and z > 0):
            raise ValueError(f"NominalDesign.boost_damping must be a finite number > 0, got {z!r}")
        return {"kp_att": self.w_att ** 2, "kd_att": 2 * self.w_att,
                "kp_att_boost": self.w_att_boost ** 2, "kd_att_boost": 2 * z * self.w_att_boost,
                "att_boost_rate": self.boost_rate, "att_boost_departing": int(bool(self.boost_departing)),
                "mixer_priority": int(self.mixer == "priority"),
                "kp_yaw": self.w_yaw ** 2, "kd_yaw": 2 * self.w_yaw,
                "kp_pos": kp, "kd_pos": kd, "ki_pos": ki, "pv_pos": kp / kd,
                "kp_alt": kp, "kd_alt": kd, "ki_alt": ki, "pv_alt": kp / kd,
                "v_up_healthy": self.v_up, "v_down_healthy": self.v_down}


@dataclass(frozen=True)
class DetectorDesign:
    """The onboard failure detector (csrc/rotorloss.c, docs/fault_detection.md).

    Residual: the measured change of (p, q) over ``window`` samples minus
    the change Euler's equations predict from the controller's own thrust
    model.  A stopped rotor leaves a residual along its signature (rotor 1:
    +q, 2: +p, 3: -q, 4: -p) of the size of its lost torque; it is declared
    when, for ``persist`` samples, that component exceeds ``ratio`` of a
    complete loss plus ``model_error`` of the predicted change plus
    ``noise``.
    """

    enable: bool = True
    window: int = 10            # samples (10 ms at 1 kHz)
    persist: int = 2            # samples
    ratio: float = 0.4          # of a complete loss's residual
    model_error: float = 0.6    # of the predicted change: l / I_xx off by up to 1.2 / 0.8, motor lag
    min_thrust: float = 0.3     # N
    noise: float = 0.05         # rad/s

    def fields(self):
        return {"det_enable": int(self.enable), "det_window": self.window,
                "det_persist": self.persist, "det_ratio": self.ratio,
                "det_model_error": self.model_error, "det_min_thrust": self.min_thrust,
                "det_noise": self.noise}


def controller_designs(name):
    """(OuterLoopDesign, NominalDesign) of a named controller: ``robust`` (the
    defaults), ``fixed`` (before the hover-spin scheduling) or ``legacy``
    (before the robustness campaigns); docs/robustness.md compares them."""
    if name == "robust":
        return OuterLoopDesign(), NominalDesign()
    if name == "fixed":
        return OuterLoopDesign.fixed(), NominalDesign.fixed()
    if name == "legacy":
        return OuterLoopDesign.legacy(), NominalDesign.legacy()
    raise ValueError(f"controller must be one of {', '.join(CONTROLLERS)}, got {name!r}")


CONTROLLERS = ("robust", "fixed", "legacy")

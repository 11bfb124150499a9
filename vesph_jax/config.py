"""Static solver configuration: everything that changes the compiled program.

A `SolverConfig` is hashable and is closed over (never traced). Two runs with the same config and
particle count share one compilation whatever their `FluidParams`.
"""

from __future__ import annotations

import dataclasses
import math

SHIFT_VELOCITY = ("absolute", "relative", "relative_max")
WALL_STRESS = ("shepard", "zero")
WALL_CONTINUITY = ("ghost", "wall")
WALL_NORMAL_GHOST = ("mirror", "free", "unilateral")
CONSTITUTIVE = ("tau", "log")
NEIGHBOUR_FORMAT = ("dense", "ordered_sparse")
TIME_SCHEME = ("midpoint", "end")
KERNEL = ("cubic", "wendland_c2")
ANTICLUMP_FORM = ("lind", "excess")
SHIFT_SPEED_TIME = ("end", "midpoint")
#: Allowed values of the string-valued choices (checked here and, before any compute, by the CLI).
CHOICE_VALUES = {
    "shift_velocity": SHIFT_VELOCITY,
    "wall_stress": WALL_STRESS,
    "wall_continuity": WALL_CONTINUITY,
    "wall_normal_ghost": WALL_NORMAL_GHOST,
    "constitutive": CONSTITUTIVE,
    "neighbour_format": NEIGHBOUR_FORMAT,
    "time_scheme": TIME_SCHEME,
    "kernel": KERNEL,
    "shift_anticlump_form": ANTICLUMP_FORM,
    "shift_speed_time": SHIFT_SPEED_TIME,
}


def check_mirror_options(mirror_x: bool, neighbour_format: str, periodic_x: bool = False) -> None:
    """Raise ValueError for choices that mirror symmetry (`SolverConfig.mirror_x`) cannot take."""
    if not mirror_x:
        return
    if neighbour_format != "dense":
        raise ValueError(
            f"mirror_x needs neighbour_format='dense', got neighbour_format={neighbour_format!r} "
            "(set mirror_x=false to run the whole drop)"
        )
    if periodic_x:
        raise ValueError("mirror_x cannot be combined with periodic_x")


@dataclasses.dataclass(frozen=True)
class SolverConfig:
    """Static configuration of the SPH solver.

    Attributes:
        dx: initial particle spacing Δx [m].
        n_fluid: number of fluid particles (they come first in the state arrays; wall particles
            follow and never move).
        box: (Lx, Ly) of the neighbour-search box [m]; positions are taken relative to `origin`.
        origin: lower-left corner of the box [m].
        periodic_x: periodic in x with period Lx (otherwise the box is a bounding box and a
            particle leaving it ends the run).
        h_factor: h = h_factor · Δx (spec §2: 1.5).
        kernel: "cubic", the M4 spline of spec §2, or "wendland_c2", the Wendland C2 kernel with
            the same support 2h, which has no pairing instability (Dehnen & Aly 2012)
            [choice: "cubic"; `kernels.KERNELS`].
        free_surface: run free-surface detection (spec §4).
        shifting: particle shifting with Taylor correction (spec §4).
        shift_band: tangential shifting law also for particles within 2h of a surface particle
            (spec §4 "near-surface band" [choice]); uses the previous step's surface flags.
        shift_velocity: "absolute" uses |v_i|, "relative" uses |v_i − v̄| (v̄ the mean fluid
            velocity) in δr = −A h |v| Δt ∇C [choice]; "relative_max" uses one scale for every
            particle, max_j |v_j − v̄| over the fluid, analogous to the U_max of δ⁺-SPH (Sun,
            Colagrossi, Marrone & Zhang 2017, Comput. Methods Appl. Mech. Engrg. 315, 25–49:
            δr = −CFL·Ma·(2h)² ∇C ≈ −4 h U_max Δt ∇C with CFL = c Δt/h), so the shift does not
            vanish where the flow is locally slow; a uniform translation still gives 0, and one
            fast particle sets the scale for all.
        shift_cap: cap on |δr| per step, in units of Δx [choice: 0.1].
        shift_anticlump: R of the anti-clumping term of Lind et al. (2012, eq. 11): the shift
            uses Σ_j V_j [1 + R (W_ij/W(Δx))ⁿ] ∇_i W_ij (n = `art_n`) instead of ∇C; 0 is the
            spec's plain ∇C, Lind et al. use R = 0.2 [choice].
        shift_anticlump_form: the weight f_ij of the anti-clumping term: "lind" is Lind et
            al.'s (W_ij/W(Δx))ⁿ; "excess" is max((W_ij/W(Δx))ⁿ − 1, 0), which acts on the pairs
            closer than Δx only [choice, session 20]. On a regular lattice Lind's term does not
            vanish at a free surface (f = 1 for the axis neighbours, < 1 for the farther ones):
            it adds to the normal part of ∇C there. The excess form is exactly zero on a
            regular lattice, edges included (`benchmarks/chaos_source.py`, results README
            "Session 20"). Its derivative jumps at r = Δx, where the axis pairs of the exact
            initial lattice sit (and stay while the drop falls rigidly): there
            `jnp.maximum` takes one side's derivative, which a derivative with respect to
            the parameters multiplies by the pair's relative displacement, zero in a rigid
            motion; a derivative with respect to the initial positions gets that one side.
        shift_speed_time: the velocity in the shift's |v| (or |v − v̄|): "end" is v^{n+1}, after
            the closing kick (sessions 1–20); "midpoint" is the drift's v^{n+½}. The shift
            moves a particle by Δt times a speed, so a speed taken at the step's end makes its
            position error first order in Δt (a shifted validation drop in free fall, Δt_auto,
            /2, /4 and 1e-6 s against 5e-7 s: error ratios 2.2 / 2.3 / 3.3, those of order 1;
            4.0 / 4.1 / 5.8, order 2, with "midpoint" or with shifting off;
            `benchmarks/shift_time_order.py`, results README session 21). Second order needs
            `time_scheme="midpoint"` too ("end" takes ∇C at x^{n+1}) [choice: "end", the
            committed results'].
        surface_threshold: ρ*/ρ₀ below which a particle is a surface candidate (paper: 0.97).
        wall_stress: polymer stress on wall particles: "shepard" (extrapolated from the fluid,
            spec §3 [choice]) or "zero".
        artificial_stress: Monaghan (2000)/Gray et al. (2001) artificial stress (spec §9).
        art_eps, art_n: ε and n of the artificial stress (0.3, 4).
        skin: neighbour-list skin in units of Δx (rebuild when a particle moved skin/2).
        capacity_multiplier: jax-md neighbour capacity multiplier at allocation.
        check_box: end the run when a particle leaves the box (free-space scenes).
        density_diffusion: δ of the Molteni & Colagrossi (2009) density-diffusion term (δ-SPH,
            0 switches it off) [choice: 0.1, the customary value]. Without it the impact's
            acoustic front rings (|ρ/ρ₀ − 1| reached 0.3 against V/c ≈ 0.08) and the negative
            pressures behind it pair particles.
        wall_continuity: velocity of a wall neighbour in the continuity equation: "ghost" (v_g,
            spec §3 [choice]) or "wall" (the wall's own velocity, as in Adami et al. 2012).
        gradient_correction: use the kernel-gradient-corrected velocity gradient k B in the
            constitutive law (`equations.correct_velocity_gradient`; Bonet & Lok 1999). The
            uncorrected k carries the lattice moment of the kernel gradient (1.0067 I at
            h = 1.5Δx, spec §2) into τ_p at every resolution: the start-up Oldroyd-B channel
            then stops converging at 2–4 % of ū∞, while with k B it falls below 1 %
            (`benchmarks/channel_convergence.py`, benchmarks/results/README.md session 11).
            The periodic channel (`PeriodicLayer` with `top_wall`) switches it on; the drop
            keeps it off [choice: off], see the README's method page.
        artificial_viscosity: α of Monaghan (1992)'s artificial viscosity (0: off) [choice].
        wall_suction: allow negative extrapolated wall pressure (Adami et al. 2012 as is);
            False clamps p_w ≥ 0 so that the fluid can leave the wall [choice].
        wall_adhesion: False keeps only the repulsive part of the normal stress force (pressure,
            polymer and artificial stress) of each wall particle on a fluid particle, so the wall
            can push the fluid but never pull it (no adhesion; with `wall_suction=False` this
            lets a drop leave the wall) [choice].
        wall_normal_ghost: normal component of the ghost velocity of a (horizontal) wall:
            "mirror" (v_g = −ṽ, Adami et al. 2012) or "free" (v_g,n = +ṽ_n: no viscous coupling
            normal to the wall) or "unilateral" (mirrored while the fluid approaches the wall,
            free while it leaves) [choice].
        viscous_eta2: η²/h² of the Morris et al. (1997) viscous term, which divides by
            r² + η² [choice: Morris's 0.01]. η² guards r → 0 (not needed for the cubic spline,
            whose W'(r) ∝ r near 0 keeps W'(r) r / r² finite), but it scales with h, so at fixed
            h/Δx it lowers the viscosity by a constant ~1.2 % that refinement does not remove
            (r²/(r² + η²) = 0.978 for the nearest neighbours, 0.989 over the lattice; the steady
            Newtonian channel runs 1.16 % fast): the start-up channel's centreline error is
            4.4 / 2.2 / 1.7 % at L/Δx = 10 / 20 / 40 with it and 2.7 / 0.5 / 0.8 % with 0
            (`benchmarks/results/README.md`, session 5). 0 is the consistent operator; the
            default stays 0.01 because the validation drop at Δx = 4e-4 clusters with 0 (min
            pair 0.48 Δx against 0.54 Δx).
        background_pressure: p_b [Pa] added to the pressure in the momentum equation,
            σ = −(p + p_b) I + τ_p (fluid and wall; the stored `p` and the wall density stay
            those of the equation of state). A constant pressure exerts no net force in the
            continuum, but it keeps σ compressive where the polymer's tension τ_xx exceeds p,
            against the tensile instability (Swegle et al. 1995; the SPH form then acts on
            particle disorder only). For confined scenes only: with a free surface it would
            push the surface out, so `free_surface=True` refuses p_b > 0 [choice: 0]. Its
            restoring force on a disordered particle travels at ~√(p_b/ρ₀), which the
            automatic Δt (`timestep`, acoustic limit with c) does not include: keep
            p_b ≪ ρ₀c² (the channel benchmark's 10 Pa is 1 % of ρ₀c² = 1000 Pa).
        pair_repulsion: ε of a soft-sphere repulsion between fluid pairs [-]: the acceleration
            ε c²/Δx (1 − r/r₀)² along x_i − x_j for r < r₀ = `pair_repulsion_radius` Δx, equal
            and opposite on the two (zero on a regular lattice and at its free surface). An
            alternative to the shift's anti-clumping term, which moves positions directly and
            amplifies a 1e-9 Δx perturbation of the drop's lattice by ~10⁷ by T = 6
            (`benchmarks/chaos_source.py`). As a force it amplifies it by ~10⁵, but under
            1e-4 Δx of noise the runs part as far and d_min scatters as much as the default's,
            so it is not a fix (benchmarks/results/README.md, session 21). Not a kernel sum:
            the cubic spline's W'(r) vanishes as r → 0, so any term through ∇W fades as a pair
            closes. Its stiffness enters the drop's automatic Δt (`drop_run.choose_dt`,
            `timestep`) [choice: 0, off].
        pair_repulsion_radius: r₀/Δx of `pair_repulsion` [choice: 0.75].
        constitutive: "tau" (exponential-Euler update of τ_p, spec §2) or "log" (the
            log-conformation update of Fattal & Kupferman, positive-definite by construction,
            spec §9) [choice].
        wall_slip: free-slip wall (tangential ghost velocity not reflected); the spec's wall is
            no-slip, this is a sensitivity option [choice].
        wall_slip_length: Navier slip length b [m] of the wall, u_t = b ∂u_t/∂n at the wall
            plane (`equations.wall_velocity`): the tangential ghost velocity is
            v_g = ṽ (b − δ)/(b + δ), δ half the mean distance between a wall particle and its
            fluid neighbours, so 0 is the spec's no-slip wall (Adami et al. 2012) and a large
            b the free slip. A contact line cannot move on a no-slip wall in the continuum
            (Huh & Scriven 1971); in SPH it moves by a numerical slip of order Δx, so the drop's
            recoil falls with refinement (benchmarks/contact_line.py). A physical b is a length
            that refinement does not shrink [choice: 0].
        neighbour_format: layout of the jax-md neighbour list and of the pair passes: "dense"
            (jax-md `Dense`, (N, K): every pair sits in both particles' rows and each pass is
            a set of row sums; computes each pair twice but needs no scatter, the faster one on
            CPU, see `benchmarks/step_speed.py`) or "ordered_sparse" (jax-md `OrderedSparse`,
            each pair once, summed with two scatters; the fluid–wall pairs are cut out by a
            static window of `wall_pairs_per_particle`) [choice].
        mirror_x: mirror symmetry about the plane x = 0 (issue 5: "a mirror-symmetry option for
            symmetric impacts that halves the particles"). The state holds the particles of one
            side only; the neighbour list holds them and their mirror images (x → −x;
            `equations.list_size`), the pair passes compute the real particles' rows only and
            gather the images' fields with v_x, τ_xy and the other x-odd fields negated
            (`equations._odd`). For scenes symmetric about x = 0 (no
            x-gravity, symmetric initial state), such as the drop impact; needs the dense list,
            a box symmetric about x = 0, and no periodicity in x. Results are the symmetric
            solution, which a full run follows until round-off breaks its symmetry.
        time_scheme: where the kick-drift-kick step takes the continuity and constitutive
            rates and the viscous force [choice]: "midpoint" (second order: pass 1 at x^{n+½}
            with the predicted midpoint density, the force with the predicted v^{n+1}, a
            midpoint constitutive step) or "end" (first order: pass 1 at x^{n+1} with ρⁿ, the
            force with v^{n+½}; the scheme of sessions 1–8); see `integrator`.
        compensated_positions: below float64, add the drift and the shift to the positions
            by Kahan summation (`integrator.compensated_add`; state fields `xc`, `yc`), so that
            increments below half the spacing of representable positions (1.9e-9 m at the
            drop's rim in float32) are not lost. A round-off sensitivity option, not the
            default: it makes the float32 validation drop differ more from float64, not less
            (`benchmarks/results/README.md`, session 15). No effect in float64 [choice: False].
        n_wall: number of wall particles (they follow the fluid particles).
        wall_pairs_per_particle: static size of the fluid–wall pair window per wall particle
            (on an undisturbed lattice a top-layer wall particle has 10 fluid neighbours within 2h
            and 15 within the list's 3.5 Δx; the window holds pairs within the list radius); a
            dense list reads `wall_row_slots` fluid neighbours per wall row.
        wall_row_window: with the dense list, compute the wall passes (ghost velocity,
            pressure and stress extrapolation) only for the wall rows that hold a fluid
            neighbour, compacted into a static window of this fraction of the wall rows, or
            of half of it when that fits (`wall_row_sizes`); a step where more rows are reached
            computes every row. The results are those of the full passes to round-off (the
            other rows get no fluid sum either way; `tests/test_pair_layouts.py`; the float64
            validation run is bit-identical, results README "Sessions 22–24"). Under `vmap`
            the window is chosen for the whole batch (`batch.batch_step`). 0 computes every
            row always; no effect with the OrderedSparse list (its wall window is
            `wall_pairs_per_particle`) [choice: 0; the drop scene's default 0.5,
            `drop_run.DROP_SOLVER_DEFAULTS`].
    """

    dx: float
    n_fluid: int
    box: tuple[float, float]
    n_wall: int = 0
    origin: tuple[float, float] = (0.0, 0.0)
    periodic_x: bool = False
    h_factor: float = 1.5
    kernel: str = "cubic"
    free_surface: bool = True
    shifting: bool = True
    shift_band: bool = True
    shift_velocity: str = "absolute"
    shift_cap: float = 0.1
    shift_anticlump: float = 0.0
    shift_anticlump_form: str = "lind"
    shift_speed_time: str = "end"
    surface_threshold: float = 0.97
    wall_stress: str = "shepard"
    artificial_stress: bool = False
    art_eps: float = 0.3
    art_n: float = 4.0
    skin: float = 0.5
    capacity_multiplier: float = 1.25
    check_box: bool = True
    wall_pairs_per_particle: float = 15.0
    density_diffusion: float = 0.1
    wall_continuity: str = "ghost"
    gradient_correction: bool = False
    artificial_viscosity: float = 0.0
    wall_suction: bool = True
    wall_adhesion: bool = True
    wall_normal_ghost: str = "mirror"
    viscous_eta2: float = 0.01
    background_pressure: float = 0.0
    pair_repulsion: float = 0.0
    pair_repulsion_radius: float = 0.75
    wall_slip: bool = False
    wall_slip_length: float = 0.0
    constitutive: str = "tau"
    neighbour_format: str = "dense"
    mirror_x: bool = False
    time_scheme: str = "midpoint"
    compensated_positions: bool = False
    wall_row_window: float = 0.0

    def __post_init__(self):
        for key, allowed in CHOICE_VALUES.items():
            if getattr(self, key) not in allowed:
                raise ValueError(f"{key} must be one of {allowed}, got {getattr(self, key)!r}")
        if not self.dx > 0:
            raise ValueError(f"dx must be > 0, got {self.dx}")
        if not (math.isfinite(self.wall_slip_length) and self.wall_slip_length >= 0):
            raise ValueError(
                f"wall_slip_length must be a finite length >= 0 [m], got {self.wall_slip_length}"
            )
        if self.wall_slip_length > 0 and self.wall_slip:
            raise ValueError(
                "wall_slip_length > 0 needs wall_slip=False (wall_slip is the free slip, b = ∞)"
            )
        if not self.viscous_eta2 >= 0:
            raise ValueError(f"viscous_eta2 must be >= 0 (η²/h²), got {self.viscous_eta2}")
        if not (math.isfinite(self.background_pressure) and self.background_pressure >= 0):
            raise ValueError(
                f"background_pressure must be a finite pressure >= 0 [Pa], got "
                f"{self.background_pressure}"
            )
        if self.background_pressure > 0 and self.free_surface:
            raise ValueError(
                "background_pressure > 0 needs a confined scene (free_surface=False): at a free "
                f"surface it pushes the fluid out; got {self.background_pressure} Pa"
            )
        if not 0 < self.pair_repulsion_radius <= 1:
            raise ValueError(
                f"pair_repulsion_radius must be in (0, 1] (units of Δx), got "
                f"{self.pair_repulsion_radius}"
            )
        if not (math.isfinite(self.pair_repulsion) and 0 <= self.pair_repulsion <= 10):
            raise ValueError(
                f"pair_repulsion must be in [0, 10] (dimensionless: the acceleration at r = 0 in "
                f"units of c²/Δx), got {self.pair_repulsion}"
            )
        if not (math.isfinite(self.wall_row_window) and 0 <= self.wall_row_window <= 1):
            raise ValueError(
                "wall_row_window must be in [0, 1] (a fraction of the wall rows; 0 reads every "
                f"row), got {self.wall_row_window}"
            )
        check_mirror_options(self.mirror_x, self.neighbour_format, self.periodic_x)
        if self.mirror_x:
            if abs(self.origin[0] + 0.5 * self.box[0]) > 1e-9 * self.box[0]:
                raise ValueError(
                    "mirror_x needs a neighbour box symmetric about x = 0, got origin "
                    f"x = {self.origin[0]} and width {self.box[0]}"
                )

    @property
    def h(self) -> float:
        """Smoothing length h [m]."""
        return self.h_factor * self.dx

    @property
    def r_cut(self) -> float:
        """Kernel support radius 2h [m]."""
        return 2.0 * self.h

    @property
    def wall_pair_capacity(self) -> int:
        """Size of the fluid–wall pair window (see `equations.wall_window`)."""
        return max(16, int(self.wall_pairs_per_particle * self.n_wall + 0.999))

    @property
    def wall_row_slots(self) -> int:
        """Fluid-neighbour slots read per wall row of a dense list (`equations.dense_wall_pairs`):
        1.6 × `wall_pairs_per_particle`, room for the compression of an impact."""
        return max(8, math.ceil(1.6 * self.wall_pairs_per_particle))

    @property
    def wall_row_sizes(self) -> tuple[int, ...]:
        """Static sizes of the wall-row windows (`wall_row_window`), ascending: a fraction f
        gives ⌈f N_w / 2⌉ and ⌈f N_w⌉, less any that would hold every wall row; () reads every
        row always (f = 0, no wall, or the OrderedSparse list)."""
        if self.wall_row_window <= 0 or self.n_wall == 0 or self.neighbour_format != "dense":
            return ()
        sizes = {math.ceil(f * self.wall_row_window * self.n_wall) for f in (0.5, 1.0)}
        return tuple(sorted(m for m in sizes if 0 < m < self.n_wall))

    @property
    def area(self) -> float:
        """Particle area Δx² [m²] (mass per unit depth is ρ₀Δx², spec §2)."""
        return self.dx * self.dx

# Default scenario of uavbc_ros: Sec. V of Tran et al. (arXiv 2011.07955), plus the
# decisions of docs/model.md for what the paper leaves open (alpha, sigma, S, T).
# Every key is SI unless its name says otherwise.  A config file may give any subset.

scenario:  # geometry and flight
  source_xy_m: [5.0, 0.0]  # horizontal position w_s of the source [m]
  destination_xy_m: [15.0, 0.0]  # horizontal position w_d of the destination [m]
  start_xy_m: [0.0, 10.0]  # initial UB position q_I (eq. 2) [m]
  end_xy_m: [20.0, 10.0]  # final UB position q_F (eq. 2) [m]
  altitude_m: 10.0  # flight altitude H [m]
  duration_s: 100.0  # flight time T = N * slot_s [s]
  slot_s: 0.5  # slot length delta_t [s]
  max_speed_mps: 20.0  # maximum UB speed V_max (eq. 1) [m/s]
  max_accel_mps2: 0.0  # maximum UB acceleration a_max: |q_{n+1} - 2 q_n + q_{n-1}| <= a_max slot_s^2, at rest at q_I and q_F (docs/model.md D11); 0 = unlimited, as in the paper [m/s^2]

radio:  # radio link (eqs. 4-6, 14-18, Lemma 1)
  source_power_w: 5.0  # source transmit power P_s [W]
  ref_gain_db: -30.0  # channel power gain omega_0 at 1 m [dB]
  noise_power_dbw: -90.0  # noise power sigma_d^2 at the destination (and at the UB when uplink_noise_normalised) [dBW]
  bandwidth_hz: 1000000.0  # system bandwidth B [Hz]
  path_loss_exponent: 2.0  # path-loss exponent alpha (eq. 5; not given in the paper)
  uplink_noise_normalised: true  # divide the uplink SNR by the noise power (docs/model.md D1); false takes gamma_u = P_s |h_su|^2 literally

backscatter:  # backscatter circuit
  eta_max: 0.5  # maximum reflection coefficient eta_max (P1:h)
  circuit_power_w: 1.0e-06  # backscatter circuit power P_c [W]

harvest:  # energy harvesting (eq. 7)
  model: linear  # energy-harvesting model: linear (eq. 7a) or nonlinear sigmoid (eq. 7b)
  efficiency: 0.9  # linear EH efficiency mu (eq. 7a)
  max_power_w: 0.0028  # saturation power Xi of the sigmoid model (eq. 7b) [W]
  beta: 1500.0  # sigmoid steepness beta (eq. 7b) [1/W]
  nu: 0.0022  # sigmoid turn-on power nu (eq. 7b) [W]

cache:  # caching (Sec. II-C)
  sigma: 0.5  # cached fraction sigma of the requested file
  demand_bits: 2000000.0  # demand S of the destination (P1:c) [bit]

buffer:  # energy buffer of the UB
  initial_energy_j: 0.0  # energy stored at mission start (the paper assumes 0) [J]
  capacity_j: 1.0  # capacity of the energy buffer [J]

solver:  # planner (Algorithms 1 and 2)
  tolerance: 0.0001  # BCD stops when the relative objective change is below this (epsilon)
  patience: 3  # stop when the relative change stays below tolerance for this many iterations in a row (1 is the paper's rule; SCA can plateau briefly)
  converged_tolerance: 1.0e-06  # a relative change below this stops the BCD at once, whatever solver.patience (the SCA has converged; 0 disables)
  replan_patience: 1  # solver.patience of a warm-started replan (its start is the previous optimum moved to the current state, so the paper's rule, 1, suffices)
  replan_method: bcd  # trajectory block of a warm-started replan: bcd (the paper's q step, about a third of the joint step's cost and as good from a warm start, CHANGELOG.md performance item 16) or joint
  max_iterations: 50  # BCD iteration limit
  tau_method: exact  # tau step: exact LP optimum of P1^tau/P2^tau, or closed_form (Theorem 1 / Proposition 1, eqs. 23 and 56)
  eta_method: exact  # eta step: exact convex optimum of P1.1^eta, or closed_form (Theorem 2, eq. 45)
  initial_trajectory: multi_start  # initial path of the BCD: straight (q_I -> q_F), via_midpoint (to the source-destination midpoint and back), via_source, via_best_rate (to the point of highest backscatter rate), or multi_start (run from all four, keep the best plan)
  method: joint  # trajectory block of the BCD: bcd is the paper's Algorithm 1/2 (q with tau fixed, P1.2^q / P2.2^q); joint widens it to (q, tau) together by SCA (docs/model.md), then the exact tau and eta steps follow as in the paper
  backend: slot_ipm  # solver of the trajectory and joint steps: slot_ipm (compiled interior-point method over the slot structure, Clarabel when it does not converge or is not built; fastest), clarabel (matrices assembled directly), or the cvxpy models cvxpy_clarabel / cvxpy_ecos (reference formulations)
  trust_region_m: 0.0  # per-iteration bound on how far any waypoint may move in one trajectory step; 0 disables it [m]
  time_limit_s: 60.0  # wall-clock limit of one plan; the best plan so far is returned when it is reached [s]
  threads: 2  # threads on which the runs of a multi-start portfolio are solved side by side (Clarabel releases the GIL); 1 runs them one after another, with the same result
  warm_start: true  # start each joint step of the slot_ipm backend from the multipliers of the run's previous one (about 40 % fewer interior-point iterations); false starts every step cold

benchmark:  # benchmark schemes (Table II)
  fixed_path: vmax_hover  # path of the fixed-trajectory benchmark (LFTra/NLFTra) via the source-destination midpoint: vmax_hover (fly at V_max, hover at the midpoint, fly back) or evenly_spaced (evenly spaced positions over (N - 1) / 2 slots per leg, no hover, as in the MATLAB code of this research line)

channel:  # simulated channel (channel_sim only)
  fading: none  # small-scale fading of the simulated channel: none (Lemma 1 rates exactly) or rician (eq. 6)
  rician_k_db: 10.0  # Rician factor K of the simulated channel [dB]
  seed: 0  # seed of the simulated fading

fleet:  # fleet of UBs sharing the source and the destination (docs/model.md, Fleets)
  size: 1  # number K of UBs planned jointly (1: the single-UB problem of the paper, exactly)
  start_xy_m: []  # initial position q_I of each UB, one [x, y] per UB (K entries); empty: UB 0 at scenario.start_xy_m, UB k offset by k * 2 * fleet.min_separation_m to the right of the flight direction [m]
  end_xy_m: []  # final position q_F of each UB, one [x, y] per UB (K entries); empty: from scenario.end_xy_m as fleet.start_xy_m [m]
  min_separation_m: 2.0  # minimum horizontal distance d_min between any two UBs at every slot start; 0: no separation constraint [m]
  cache_sigma: []  # cached fraction sigma_k of the file held by each UB (K entries, distinct parts of the file, sum <= 1); empty: cache.sigma / K each

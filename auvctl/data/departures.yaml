# The departures from the paper that bear on its Table 4, one line of why each, for the
# reproduction report (auvctl report). Each id and title is a heading of docs/model.md §13,
# where the full statement lives (tests/test_report.py keeps the two in step).
- id: D1
  title: Signs
  why: The paper's text lost minus signs, subscripts and absolute-value bars; every equation was re-derived and checked by simulation.
- id: D2
  title: Table 2 units and signs
  why: Read in SI with hydrodynamic numbers as positive magnitudes; Fossen's negative derivatives fed to these equations make M indefinite.
- id: D6
  title: Thruster matrix
  why: The printed matrix lost its signs and is singular; T_p is built from an assumed geometry (alpha 45 deg, l1 0.10, l2 0.15, l4 0.10 m).
- id: D7
  title: Reference
  why: psi_d = atan2(y_d', x_d'); the printed atan jumps by pi at 5 s and 15 s.
- id: D9
  title: Noise
  why: The paper gives neither the size nor the entry point of its noise; seeded sensor noise of std 0.001 on all 12 channels.
- id: D11
  title: Error frames and wrapping
  why: Angle errors are wrapped; the paper's 6.27 rad yaw "bound" is the 2 pi jump of psi_d at t = 10 s, not a tracking error.
- id: D12
  title: Computed torque with J
  why: The law maps the NED error acceleration through J^-1 and J_dot instead of the paper's frame-mixed Eqs. 7, 11, 14-15.
- id: D13
  title: Reaching law
  why: Eq. 13 and the prose disagree on which side of |s| = 1 gets the lower exponent; auvctl follows the equation.
- id: D14
  title: SMC law
  why: The paper names only a constant-rate reaching law; auvctl uses s = lam e + lam1 e_dot, s_dot = -xi sign(s) with Table 3's gains.
- id: D18
  title: Disturbance compensation
  why: Eq. 15 hands the law the true disturbance (compensation=feedforward, the Table 4 setting); unknown, Table 3's gains reach 85 deg of pitch in 4-6 s.
- id: D22
  title: Reward
  why: Eq. 26's printed conditions reward large errors; they are swapped, and its unstated constants are auvctl's own.
- id: D25
  title: Default training setting
  why: The shipped DIISMC policy is a gain schedule trained with randomized starts and a chattering cost, not the paper's setting (experiment=paper_training).
- id: D28
  title: Integrator
  why: The paper's Simulink solver is not named; fixed-step RK4 with the thrust held over a step.
- id: D30
  title: Seeds
  why: Statistics are means over eval.seeds noise seeds; the paper shows one run.

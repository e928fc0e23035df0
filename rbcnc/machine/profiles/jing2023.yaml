# rbcnc machine profile: the four-roll CNC profile bending machine of
# Jing et al., "Design and development of high precision four roll CNC roll
# bending machine and automatic control model", Sci. Rep. 13:12954 (2023).
# Values marked (paper) come from the paper; the rest are rbcnc's documented
# choices (docs/forming.md), to be changed for another machine.
rbcnc-machine: 1
name: jing2023
description: Four-roll CNC profile bending machine of Jing et al. (2023)

rolls:
  upper_diameter: 200.0        # mm (paper)
  lower_diameter: 200.0        # mm (paper)
  side_diameter: 104.0         # mm (paper)
  side_inclination_deg: 25.0   # guide angle from vertical, leaning toward the pinch as the roll rises (paper)
  side_x0: 190.0               # mm, horizontal pinch -> side-roll centre at d = 0 (rbcnc choice)

position_accuracy: 0.01        # mm, servo electric cylinders (paper)

axes:                          # travel, max rate (unit/s) and acceleration (unit/s^2)
  Z:  {min: -5000.0, max: 5000.0, rate: 100.0, accel: 200.0}   # mm (rbcnc choice)
  X1: {min: 0.0, max: 60.0, rate: 10.0, accel: 50.0}           # mm along the guide (rbcnc choice)
  X2: {min: 0.0, max: 60.0, rate: 10.0, accel: 50.0}           # mm along the guide (rbcnc choice)
  U:  {min: 0.0, max: 40.0, rate: 20.0, accel: 100.0}          # mm of opening, 0 = closed (rbcnc choice)
  P:  {min: 0.0, max: 20.0, rate: 10.0, accel: 50.0}           # kN of clamp force (rbcnc choice)

clamp:
  default_force: 8.0           # kN, M10 / G70 without P (rbcnc choice)
  feeding_minimum: 2.0         # kN: Z moves only when clamped at least this hard (rbcnc choice)
  open_position: 20.0          # mm of U for M11 / G28: clears the profile (rbcnc choice)

bending:
  default_feed: 3000.0         # mm/min of Z for a cycle with no F in force (rbcnc choice)
  min_margin: 60.0             # mm: shortest straight edge a pre-bend can leave (rbcnc choice:
                               #   the end must still reach past the side roll's contact point)
  max_passes: 20               # the most passes one G72 may ask for (rbcnc choice)
  prebend_overlap: 20.0        # mm a pre-bend drives past the side roll's reach, so that rolling
                               #   takes over where the pre-bend stops (rbcnc choice)
  correction_band: 0.10        # the force loop may move a planned feed by up to ±10 % (rbcnc choice;
                               #   0 turns the loop off): check and dry-run check both ends

max_dwell: 600.0               # s: the longest G4 a program may ask for (rbcnc choice)
max_cycle_time: 3600.0         # s: a program estimated to run longer is warned of (W505) (rbcnc choice)

verify:
  straight_sagitta: 1.0        # mm: verify counts an R0 segment straight when it bows less (rbcnc choice)

limits:                        # what the machine can give; a cycle that needs more is E516
  side_roll_force_kN: 10.0     # per side roll (rbcnc assumption: the paper names servo electric
                               #   cylinders but not their force; 10 kN bends its 40 mm aluminium
                               #   profiles with a margin of about 5)
  drive_torque_Nm: 500.0       # on the upper roll (rbcnc assumption, the same reasoning)

handling:                      # mm of stock to hold a drawn part by, cut off after bending (rbcnc import)
  leading_allowance: 60.0      #   at least bending.min_margin (rbcnc choice: that minimum)
  trailing_allowance: 60.0

simulation:
  side_roll_stiffness: 20000.0 # N/mm: how much the side roll's frame gives under the bending force,
                               #   in the simulator's plant (rbcnc assumption, docs/forming.md "The plant")

# Drive link register map (the default map of docs/drive-link.md).
link:
  unit: 1
  word_order: high_first       # 32-bit values: high word first
  block_size: 32               # holding registers per axis
  bases: {Z: 0, X1: 32, X2: 64, U: 96, P: 128}
  offsets:
    controlword: 0
    statusword: 1
    mode: 2
    mode_display: 3
    target: 4
    velocity: 6
    acceleration: 8
    actual: 10
    error_code: 12
    torque: 13                 #   torque actual value (0x6077), ‰ of rated torque (drive-link v1.1)
    watchdog: 14               #   communication watchdog, ms (drive-link v1.1)
  force_per_permille:          # what 1 ‰ of rated torque means on each axis (drive-link v1.1 defaults)
    Z: 1.0                     #   N·m on the upper roll
    X1: 20.0                   #   N of side-roll force (500 ‰ = 10 kN)
    X2: 20.0
    U: 20.0
    P: 20.0                    #   N of clamp force
  window:                      # accepted |actual - target| after a move, axis units
    Z: 0.01                    #   the cylinders' accuracy (paper) for the length axes
    X1: 0.01
    X2: 0.01
    U: 0.01
    P: 0.05                    #   kN (rbcnc choice)
  scale:                       # register counts per axis unit (0.001 unit)
    Z: 1000
    X1: 1000
    X2: 1000
    U: 1000
    P: 1000
  timing:                      # seconds (rbcnc choices)
    poll: 0.0005               #   between status reads while waiting
    step_timeout: 2.0          #   for each CiA 402 state change and set-point acknowledge
    deadline_factor: 2.0       #   a move must reach its target within this x its planned time ...
    deadline_slack: 1.0        #   ... plus this
    master_gap: 0.05           #   between the two start reads that look for another master
    stop_timeout: 0.1          #   per request on the stop path

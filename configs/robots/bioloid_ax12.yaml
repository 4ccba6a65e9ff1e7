# Bioloid-style humanoid: 18 x AX-12A, Protocol 1.0, IDs 1-18 (same order as the OP3 without
# the head). 1024 ticks over 300 degrees, 0 rad = tick 512. Shares the OP3-like URDF for
# kinematics and simulation (its head joints stay at 0).
name: bioloid_ax12
urdf: op3_like.urdf
protocol: 1.0
port: /dev/ttyUSB0
baud_rate: 1000000
control_rate_hz: 50
rest_pose_deg: {l_sho_roll: 8, r_sho_roll: -8, l_el: -20, r_el: -20, l_hip_pitch: -15, r_hip_pitch: -15,
                l_knee: 30, r_knee: 30, l_ank_pitch: -15, r_ank_pitch: -15}
servos:
  - {joint: r_sho_pitch, id: 1, model: AX-12A, direction: -1, zero_offset_ticks: 0, min_deg: -145, max_deg: 145, velocity_limit_dps: 240}
  - {joint: l_sho_pitch, id: 2, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -145, max_deg: 145, velocity_limit_dps: 240}
  - {joint: r_sho_roll, id: 3, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -100, max_deg: 0, velocity_limit_dps: 240}
  - {joint: l_sho_roll, id: 4, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: 0, max_deg: 100, velocity_limit_dps: 240}
  - {joint: r_el, id: 5, model: AX-12A, direction: -1, zero_offset_ticks: 0, min_deg: -140, max_deg: 0, velocity_limit_dps: 240}
  - {joint: l_el, id: 6, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -140, max_deg: 0, velocity_limit_dps: 240}
  - {joint: r_hip_yaw, id: 7, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -20, max_deg: 20, velocity_limit_dps: 240}
  - {joint: l_hip_yaw, id: 8, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -20, max_deg: 20, velocity_limit_dps: 240}
  - {joint: r_hip_roll, id: 9, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -30, max_deg: 10, velocity_limit_dps: 240}
  - {joint: l_hip_roll, id: 10, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -10, max_deg: 30, velocity_limit_dps: 240}
  - {joint: r_hip_pitch, id: 11, model: AX-12A, direction: -1, zero_offset_ticks: 0, min_deg: -90, max_deg: 25, velocity_limit_dps: 240}
  - {joint: l_hip_pitch, id: 12, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -90, max_deg: 25, velocity_limit_dps: 240}
  - {joint: r_knee, id: 13, model: AX-12A, direction: -1, zero_offset_ticks: 0, min_deg: 0, max_deg: 120, velocity_limit_dps: 240}
  - {joint: l_knee, id: 14, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: 0, max_deg: 120, velocity_limit_dps: 240}
  - {joint: r_ank_pitch, id: 15, model: AX-12A, direction: -1, zero_offset_ticks: 0, min_deg: -60, max_deg: 60, velocity_limit_dps: 240}
  - {joint: l_ank_pitch, id: 16, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -60, max_deg: 60, velocity_limit_dps: 240}
  - {joint: r_ank_roll, id: 17, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -30, max_deg: 30, velocity_limit_dps: 240}
  - {joint: l_ank_roll, id: 18, model: AX-12A, direction: 1, zero_offset_ticks: 0, min_deg: -30, max_deg: 30, velocity_limit_dps: 240}

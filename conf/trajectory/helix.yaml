# The helix of Eq. 27: x = R sin(wt), y = R cos(wt) - R, z = v_z t, w = 2 pi / period.
defaults:
  - /schema/trajectory@_here_: helix
  - _self_

radius: 2.0      # R [m]
period: 20.0     # T2 [s]
sink_rate: 0.1   # v_z [m/s]

# Objects of the depalletizing cell whose weight is known (paper Fig. 1: the database of registered objects).
# acceleration_override: tuned on the shift's 16 held-out RRT transfers by
#   evoplan registry tune recipes/paper-ur5.yaml --registry recipes/registry.yaml --set=depalletize.transfers=16
# the slowest uniform override any of them needs (speed-adjust bisection), rounded down to 0.001
# and re-checked at the executor's rate on every transfer.
objects:
- name: paper-towels
  mass_kg: 0.8
  acceleration_override: 1.0
- name: canned-soup-6
  mass_kg: 2.4
  acceleration_override: 0.727
- name: detergent-case
  mass_kg: 4.2
  com_offset_m: [0.0, 0.01, 0.0]
  acceleration_override: 0.416

# Objects of the depalletizing cell whose weight is known and whose speed a technician has tuned by hand
# (paper Fig. 1: the database of registered objects). acceleration_override is the uniform acceleration
# scale found for each (here: the per-mass bisection of `speed-adjust`, rounded down as a technician would).
objects:
  - name: paper-towels
    mass_kg: 0.8
    acceleration_override: 1.0
  - name: canned-soup-6
    mass_kg: 2.4
    acceleration_override: 0.9
  - name: detergent-case
    mass_kg: 4.2
    com_offset_m: [0.0, 0.01, 0.0]
    acceleration_override: 0.55

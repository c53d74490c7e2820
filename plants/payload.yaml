# The paper's transported object (Section III-D): a cylinder of 100 mm diameter and 50 mm height on a
# strut of 10 mm diameter and 50 mm length, along +z of the sensor frame (the strut mounting).
# The object's centre is therefore 75 mm along +z. Its mass is drawn per episode from mass_range_kg.
name: paper-cylinder
strut:
  diameter_m: 0.010
  length_m: 0.050
  mass_kg: 0.0106   # aluminium rod: 2700 kg/m^3 * pi * (0.005 m)^2 * 0.050 m
object:
  diameter_m: 0.100
  height_m: 0.050
mass_range_kg: [0.0, 5.0]
com_offset_m: [0.0, 0.0, 0.0]   # biased packing: the object's mass centre relative to its geometric centre

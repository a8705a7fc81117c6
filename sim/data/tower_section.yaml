# A lattice-tower section: four corner legs on a tapering square, horizontal bracing at
# each level and X bracing in every face panel. Lengths in metres, members from the
# catalogue: one name for every level, or a list of one per level (bottom to top; legs
# given a list become one member per panel, leg0.0 .. leg3.<levels-1>).
# roll_deg turns each kind of section about its axis from the member frame's AoA 0 (the
# approach nearest the horizontal), as the members are bolted in. Describe your own
# section in a file of this form.
schema: trusstouch-tower/1
id: tower-section-a
base_width: 1.2        # leg spacing at the bottom
top_width: 1.0         # leg spacing at the top
height: 2.4
levels: 3              # panels stacked up the section
legs: L65x65x7
horizontals: [T60x60x7, UPN80, IPE80]
diagonals: [L50x50x5, T50x50x6, SHS50x50x4]
roll_deg: {legs: 45, horizontals: 0, diagonals: 90}

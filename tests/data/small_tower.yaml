# A two-panel tower of set-1 profiles, for sim-in-the-loop tests.
schema: trusstouch-tower/1
id: small-tower
base_width: 1.1
top_width: 1.0
height: 1.6
levels: 2
legs: SHS50x50x4
horizontals: [T50x50x6, L50x50x5]
diagonals: [L50x50x5, T50x50x6]
roll_deg: {legs: 0, horizontals: 30, diagonals: 90}

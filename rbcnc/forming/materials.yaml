# rbcnc material library: linear-elastic / linear-hardening (bilinear) data.
# modulus: Young's modulus E, GPa.  poisson: Poisson's ratio.
# yield: 0.2 % proof stress, MPa.  hardening: tangent modulus E_t after yield, MPa,
#   estimated as the secant from yield to ultimate strength over the uniform
#   elongation, (UTS - yield) / (elongation - 0.002), from the same source.
# Values are typical (minimum) handbook values; a shop overrides them in the
# program (MATERIAL "6063-T5" YIELD=160) with its own mill certificates.
# plant: the simulator's own material model (docs/forming.md, "The plant"):
#   Swift hardening sigma = K (e0 + ep)^n, K = yield / e0^n; scatter_pct: piece-to-piece
#   yield scatter (s.d.).  n from Kalpakjian & Schmid, Manufacturing Engineering and
#   Technology, Table 2.3 (6061-T6 0.05, 2024-T4 0.16, 304 annealed 0.45, low-carbon
#   steel 0.26) where the alloy is listed; 6063-T5, 7075-T6, Q235 and S355 are rbcnc's
#   assumptions from the nearest listed alloy, as are every e0 and every scatter.
rbcnc-materials: 1
materials:
  6063-T5:
    {source: "Al-Mg-Si extrusion alloy (the paper's Z profile). ASM Handbook Vol. 2 / MatWeb: E 68.9 GPa, YS 145 MPa, UTS 186 MPa, elong. 12 %",
     modulus: 68.9, poisson: 0.33, yield: 145.0, hardening: 350.0,
     plant: {swift_n: 0.08, swift_e0: 0.004, scatter_pct: 1.0}}
  6061-T6:
    {source: "ASM Handbook Vol. 2 / MatWeb: E 68.9 GPa, YS 276 MPa, UTS 310 MPa, elong. 12 %",
     modulus: 68.9, poisson: 0.33, yield: 276.0, hardening: 290.0,
     plant: {swift_n: 0.05, swift_e0: 0.004, scatter_pct: 1.0}}
  2024-T3:
    {source: "ASM Handbook Vol. 2 / MatWeb: E 73.1 GPa, YS 345 MPa, UTS 483 MPa, elong. 18 %",
     modulus: 73.1, poisson: 0.33, yield: 345.0, hardening: 790.0,
     plant: {swift_n: 0.16, swift_e0: 0.005, scatter_pct: 1.5}}
  7075-T6:
    {source: "ASM Handbook Vol. 2 / MatWeb: E 71.7 GPa, YS 503 MPa, UTS 572 MPa, elong. 11 %",
     modulus: 71.7, poisson: 0.33, yield: 503.0, hardening: 670.0,
     plant: {swift_n: 0.06, swift_e0: 0.004, scatter_pct: 1.5}}
  Q235:
    {source: "GB/T 700-2006 carbon structural steel: ReH >= 235 MPa, Rm 370-500 MPa, A >= 26 %; E 206 GPa (GB 50017)",
     modulus: 206.0, poisson: 0.30, yield: 235.0, hardening: 660.0,
     plant: {swift_n: 0.22, swift_e0: 0.01, scatter_pct: 3.0}}
  S355:
    {source: "EN 10025-2 S355JR: ReH >= 355 MPa, Rm 470-630 MPa, A >= 22 %; E 210 GPa (EN 1993-1-1)",
     modulus: 210.0, poisson: 0.30, yield: 355.0, hardening: 675.0,
     plant: {swift_n: 0.17, swift_e0: 0.01, scatter_pct: 3.0}}
  304:
    {source: "ASTM A240 type 304 (annealed): YS >= 205 MPa (typ. 215), UTS >= 515 MPa (typ. 505-515), elong. 40 %; E 193 GPa",
     modulus: 193.0, poisson: 0.29, yield: 215.0, hardening: 725.0,
     plant: {swift_n: 0.45, swift_e0: 0.02, scatter_pct: 2.0}}

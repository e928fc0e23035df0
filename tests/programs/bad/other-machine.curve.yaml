rbcnc-curve: 1
machine: another-machine
material: 6063-T5
section: {kind: Z, H: 40, B: 20, T: 2}
trials:
  - {d: 18.40, R: 1012.4}

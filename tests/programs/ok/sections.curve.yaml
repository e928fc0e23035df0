rbcnc-curve: 1
machine: jing2023
material: S355
section: {kind: TUBE, D: 40, T: 2}
model: default
trials: []

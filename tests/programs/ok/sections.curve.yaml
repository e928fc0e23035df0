rbcnc-curve: 1

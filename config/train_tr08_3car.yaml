# The paper's three-car train in open air (Sec. 6): each car's lift and pitching-moment
# coefficients at 600 km/h, car 1 leading. Used by `maglev critical --cars config/train_tr08_3car.yaml`.
# The couplers (stiffness, damping, offset) are the vehicle file's `train` section unless given here.
cars:
  - {cl: 0.6,  cth: 1.0}     # front car
  - {cl: 0.1,  cth: 0.035}   # middle car
  - {cl: 0.35, cth: 0.78}    # rear car

"""The plant the controller flies, one concept per module:

dynamics      the coupled plant M q'' + C q' + G = tau + [tau_dL; 0] (eq. (9)) and the
              decoupled one (locked and shape equations), as CasADi expressions
options       what the plant may add beyond the paper's model: rotor lag, body drag, wind,
              payload ([rotors], [drag], [wind], [payload]; PlantOptions)
disturbances  time-varying disturbances tau_dL(t) and measurement noise (steps, sinusoids,
              Dryden gusts)
"""

# Weights on the control action, published by the tuner at the agent rate (2 Hz).

std_msgs/Header header      # stamp: sim time the weights were chosen at
uint64 step                 # agent-step counter (0, 1, 2, ...)
float64[4] w_df             # diagonal of W_df, wheel order FL, FR, RL, RR, each in [40, 1000] [-]
string source               # who chose them: "ddpg", "ga", "manual", "random", "fallback",
                            # "domain_guard" (manual weights where the policy never was) or
                            # "sideslip_shield" (manual weights the controller's shield chose)

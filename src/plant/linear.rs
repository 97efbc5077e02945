//! Reduced slip model (11), equilibria (12)-(14), Jacobian (16) and Routh-Hurwitz (17). (in progress)

# Chosen by python -m train tune (train/tuning/): per env id, the best trial's config of each method.
dualarm/Baxter-v1:
  bc:
    algo: bc
    bc_epochs: 15
    bc_steps: 20000
    hyperparams:
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    tuned_score: 50.09
  bc_ppo_shielded:
    algo: ppo
    bc_epochs: 21
    bc_steps: 50000
    hyperparams:
      learning_rate: 0.000258817021493792
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 64
        - 64
    max_tracking_error: 0.3
    pretrain: bc
    shield: rnn
    tuned_score: 219.72
  ppo:
    algo: ppo
    hyperparams:
      learning_rate: 0.0003177506053972025
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: none
    tuned_score: 205.46
  ppo_lagrangian:
    algo: ppo
    constraint: lagrangian
    cost_limit: 1.0489437621395998
    hyperparams:
      learning_rate: 0.00022445996098643172
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    lambda_lr: 0.005417758855116338
    max_tracking_error: 0.3
    tuned_score: 215.15
  ppo_penalty:
    algo: ppo
    constraint: penalty
    cost_weight: 0.10833940339191803
    hyperparams:
      learning_rate: 8.67722490522216e-05
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: 0.3
    tuned_score: 206.41
  ppo_residual:
    algo: ppo
    hyperparams:
      learning_rate: 5.6735776576151486e-05
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: 0.6
    residual: true
    residual_scale: 0.020403078330967394
    shield: rnn
    tuned_score: 244.63
  ppo_shielded:
    algo: ppo
    hyperparams:
      learning_rate: 0.0003177506053972025
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: rnn
    tuned_score: 220.23
  sac:
    algo: sac
    hyperparams:
      gradient_steps: 1
      learning_rate: 0.00017553132923310116
      policy_kwargs:
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: none
    tuned_score: 68.79
  sac_lagrangian:
    algo: sac
    constraint: lagrangian
    cost_limit: 2.2136914688782374
    hyperparams:
      gradient_steps: 2
      learning_rate: 0.000258817021493792
      policy_kwargs:
        net_arch:
        - 64
        - 64
    lambda_lr: 0.03517964032104083
    max_tracking_error: 0.3
    tuned_score: 32.5
  sac_shielded:
    algo: sac
    hyperparams:
      gradient_steps: 1
      learning_rate: 0.00017553132923310116
      policy_kwargs:
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: rnn
    tuned_score: 78.43
dualarm/Modular-v1:
  bc:
    algo: bc
    bc_epochs: 35
    bc_steps: 100000
    hyperparams:
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    tuned_score: 140.17
  bc_ppo_shielded:
    algo: ppo
    bc_epochs: 16
    bc_steps: 20000
    hyperparams:
      learning_rate: 0.00017553132923310116
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    pretrain: bc
    shield: rnn
    tuned_score: 241.99
  ppo:
    algo: ppo
    hyperparams:
      learning_rate: 0.0007944610030640503
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: null
    shield: none
    tuned_score: 237.46
  ppo_lagrangian:
    algo: ppo
    constraint: lagrangian
    cost_limit: 0.1076275135912758
    hyperparams:
      learning_rate: 0.000847251997453302
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 64
        - 64
    lambda_lr: 0.04880441634946438
    max_tracking_error: null
    tuned_score: 236.92
  ppo_penalty:
    algo: ppo
    constraint: penalty
    cost_weight: 0.39275679182761614
    hyperparams:
      learning_rate: 0.0005031967410461377
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: 0.3
    tuned_score: 242.23
  ppo_residual:
    algo: ppo
    hyperparams:
      learning_rate: 0.0005244546749719992
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: 0.3
    residual: true
    residual_scale: 0.02110834225092233
    shield: rnn
    tuned_score: 249.38
  ppo_shielded:
    algo: ppo
    hyperparams:
      learning_rate: 0.000447663914338336
      policy_kwargs:
        log_std_init: -1.0
        net_arch:
        - 128
        - 128
    max_tracking_error: null
    shield: rnn
    tuned_score: 240.52
  sac:
    algo: sac
    hyperparams:
      gradient_steps: 1
      learning_rate: 0.00017553132923310116
      policy_kwargs:
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: none
    tuned_score: 166.25
  sac_lagrangian:
    algo: sac
    constraint: lagrangian
    cost_limit: 3.5131829785321553
    hyperparams:
      gradient_steps: 2
      learning_rate: 0.0008039690675437348
      policy_kwargs:
        net_arch:
        - 64
        - 64
    lambda_lr: 0.019689502921181056
    max_tracking_error: 0.3
    tuned_score: 199.3
  sac_shielded:
    algo: sac
    hyperparams:
      gradient_steps: 1
      learning_rate: 0.0008680584109413783
      policy_kwargs:
        net_arch:
        - 256
        - 256
    max_tracking_error: 0.3
    shield: rnn
    tuned_score: 217.51

# Recipe-component variants of docs/TRAINING.md: run name -> (recipe, TrainConfig overrides).
# Train each with: metric-planner train --recipe <recipe> --seed <s> --config <file with the overrides>
dflt_white:     {recipe: default, overrides: {noise_kind: white, project: false}}
dflt_noproj:    {recipe: default, overrides: {project: false}}
dflt_whiteproj: {recipe: default, overrides: {noise_kind: white}}
dflt_ratio:     {recipe: default, overrides: {loss: ratio}}
dflt_nobarrier: {recipe: default, overrides: {barrier_weight: 0.0}}
dflt_nofree:    {recipe: default, overrides: {free_weight: 0.0}}
dflt_nosup:     {recipe: default, overrides: {barrier_weight: 0.0, free_weight: 0.0}}
dflt_margin15:  {recipe: default, overrides: {pos_margin: 0.15, project: false}}
paper_margin15: {recipe: paper, overrides: {pos_margin: 0.15}}
dflt_sharp:     {recipe: default, overrides: {inner_frac: 0.92, inner_target: 19.0, rim_target: 3.0}}

# The scripted teacher's steps in this demonstration (seconds from its first step), for scoring
# a segmentation only (lfd_data.phases); learning never reads this file.
format: lfd.teacher_phases
version: 1
demo_id: pp_b_05
task_name: pick_and_place
variant: fast
teacher_seed: 25
arm: left
source: recorded by lfd record from the sim bridge's /lfd/teacher_phases (speed 1)
phases:
- {name: reach_red, start: 0.2083, end: 1.9419}
- {name: grasp_lift, start: 1.8255, end: 3.2231}
- {name: return_home_1, start: 3.153, end: 4.4193}
- {name: place, start: 4.1935, end: 7.4705}
- {name: return_home_2, start: 7.4254, end: 9.5852}

"""What the offline runner and the ROS learner share above the adaptation loop: configs, the DPO agent, the
robot task as its interface describes it, references, summaries. No simulator, no experiment layer."""

<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="Drive">
      <SubTree ID="Navigation" goal="{/task/nav_goal}"/>
    </Sequence>
  </BehaviorTree>
  <BehaviorTree ID="Navigate">
    <NavigateTo name="Drive" goal_key="{goal}"/>
  </BehaviorTree>
</root>
